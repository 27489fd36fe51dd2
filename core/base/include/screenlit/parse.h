// SPDX-License-Identifier: MIT
// screenlit — parsing of the small values users type (light directions), shared by the
// command line and the OIIO plugin so that both read "x,y,z" the same way.
#pragma once

#include <string>

#include "screenlit/vec3.h"

namespace screenlit {

/// Parses "x,y,z" (commas and/or spaces) into a finite vector; Error naming `what`
/// otherwise. Does not normalise.
Vec3 ParseVec3(const std::string& text, const std::string& what);

/// A light direction as users give it: normalised; Error naming `what` for a zero or
/// non-finite vector, or one below the surface (z < 0: the object would be lit from behind,
/// a black image). z = 0 (grazing) is allowed.
Vec3 CheckLightDirection(Vec3 v, const std::string& what);

/// ParseVec3 + CheckLightDirection.
Vec3 ParseLightDirection(const std::string& text, const std::string& what);

/// Parses a finite number; Error naming `what` otherwise.
double ParseNumber(const std::string& text, const std::string& what);

}  // namespace screenlit
