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

/// Parses a finite number; Error naming `what` otherwise.
double ParseNumber(const std::string& text, const std::string& what);

}  // namespace screenlit
