// SPDX-License-Identifier: MIT
// screenlit — the light of a lit monitor patch: a near, planar area emitter turned
// into the equivalent distant light (vector irradiance) at a surface point.
//
// For a Lambertian receiver with normal n and albedo ρ, an emitter that lies wholly
// above the receiver's tangent plane gives irradiance E(n) = n·S, with the vector
// irradiance  S = ∫_A L(θe) cosθe ω / d² dA  (= ∫_Ω L ω dω).  The pixel records
// I = (ρ/π) n·S, so the patch is exactly a distant light of direction S/|S| and
// intensity |S|/π.  (J. J. Clark, "Photometric stereo using LCD displays", Image and Vision
// Computing, doi 10.1016/j.imavis.2008.10.011; Lambert's polygon formula; docs/capture.md.)
#pragma once

#include <array>
#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {

/// A planar quadrilateral emitter given by its corners in order around the
/// boundary (for a monitor patch: top-left, top-right, bottom-right, bottom-left).
using Quad = std::array<Vec3, 4>;

/// Exact vector irradiance at point `o` of a uniform isotropic (Lambertian)
/// planar polygon of radiance `radiance` (Lambert's polygon formula):
///   S = (L/2) Σ_i Θ_i Γ̂_i,  Θ_i = ∠(u_i, u_{i+1}),  Γ̂_i = unit(u_i × u_{i+1}),
/// with u_i the unit vectors from `o` to the vertices. The sign is chosen so that S
/// points from `o` towards the polygon; the vertex order may be either way round.
Vec3 PolygonVectorIrradiance(const std::vector<Vec3>& corners, Vec3 o, double radiance = 1.0);
Vec3 QuadVectorIrradiance(const Quad& q, Vec3 o, double radiance = 1.0);

/// Closed form for the rectangle [x1,x2]×[y1,y2] in the plane z = h > 0 facing −z,
/// seen from the origin (Lambert's polygon formula), for uniform radiance. Used as a check.
Vec3 ParallelRectangleVectorIrradiance(double x1, double x2, double y1, double y2, double h,
                                       double radiance = 1.0);

/// Vector irradiance by n×n Gauss–Legendre quadrature over a parallelogram quad,
/// for an emitter whose radiance falls off as L·cos^k(θe) (k = `profile_exponent`;
/// k = 0 is the uniform emitter, LCD panels are roughly k ≈ 1–2).
Vec3 QuadratureVectorIrradiance(const Quad& q, Vec3 o, double radiance, double profile_exponent,
                                int n);

/// Clark's small-patch (point) approximation: the whole patch concentrated at its
/// centre, S ≈ L(θe)·A·cosθe/d² · ω. Its error grows as (a/d)² for a patch of size a
/// at distance d (0.15° / +0.6 % for a 5 cm patch at 30 cm; 4° / +16 % for half a
/// 22" monitor).
Vec3 ClarkVectorIrradiance(const Quad& q, Vec3 o, double radiance, double profile_exponent = 0.0);

/// The unit normal of the quad's plane, oriented towards `o`.
Vec3 QuadNormalTowards(const Quad& q, Vec3 o);
double QuadArea(const Quad& q);
Vec3 QuadCentroid(const Quad& q);

/// Gauss–Legendre nodes and weights on [0,1] (n points, 1 ≤ n ≤ 64).
void GaussLegendre01(int n, std::vector<double>& nodes, std::vector<double>& weights);

}  // namespace screenlit
