// SPDX-License-Identifier: MIT
#include "screenlit/parse.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "screenlit/error.h"

namespace screenlit {

Vec3 ParseVec3(const std::string& text, const std::string& what) {
    std::string s = text;
    for (char& c : s)
        if (c == ',')
            c = ' ';
    std::istringstream ss(s);
    double v[3];
    std::string rest;
    if (!(ss >> v[0] >> v[1] >> v[2]) || (ss >> rest))
        throw Error(what + ": expected three numbers x,y,z, got '" + text + "'");
    Vec3 r(v[0], v[1], v[2]);
    if (!IsFinite(r))
        throw Error(what + ": not a finite vector: '" + text + "'");
    return r;
}

Vec3 CheckLightDirection(Vec3 v, const std::string& what) {
    if (!IsFinite(v) || Length(v) < 1e-9)
        throw Error(what + ": the light direction is a zero or invalid vector");
    const Vec3 n = Normalize(v);
    if (n.z < 0.0) {
        char buf[160];
        std::snprintf(buf, sizeof buf,
                      ": %g,%g,%g points below the surface (z < 0, %.1f deg from the zenith): the light must be "
                      "above the object (z >= 0)",
                      v.x, v.y, v.z, std::acos(std::clamp(n.z, -1.0, 1.0)) * 180.0 / 3.14159265358979323846);
        throw Error(what + buf);
    }
    return n;
}

Vec3 ParseLightDirection(const std::string& text, const std::string& what) {
    return CheckLightDirection(ParseVec3(text, what), what);
}

double ParseNumber(const std::string& text, const std::string& what) {
    std::istringstream ss(text);
    double v;
    std::string rest;
    if (!(ss >> v) || (ss >> rest) || !std::isfinite(v))
        throw Error(what + ": expected a number, got '" + text + "'");
    return v;
}

}  // namespace screenlit
