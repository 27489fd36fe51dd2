// SPDX-License-Identifier: MIT
// screenlit — the sampled region of a capture: the spherical convex hull of its light
// directions, and the angular distance of any light from it. The relit mode blends HSH
// towards Lambert by this distance (docs/format.md, "Relighting").
#pragma once

#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {

/// The vertices (unit vectors) of the spherical convex hull of `dirs`, counter-clockwise
/// seen from outside the sphere. The hull is taken in the gnomonic projection about the
/// mean direction, so it needs every direction within 85° of that mean; otherwise (or for
/// fewer than one direction) it returns an empty vector and callers use the cone.
/// One or two distinct directions give a point or an arc (distance to them still works).
std::vector<Vec3> SphericalHull(const std::vector<Vec3>& dirs);

/// Angular distance (degrees) of direction `l` outside the region bounded by `hull`:
/// 0 inside or on it, else the angle to its nearest boundary point.
double HullDistanceDeg(const std::vector<Vec3>& hull, Vec3 l);

}  // namespace screenlit
