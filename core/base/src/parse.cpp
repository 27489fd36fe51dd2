// SPDX-License-Identifier: MIT
#include "screenlit/parse.h"

#include <cmath>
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

double ParseNumber(const std::string& text, const std::string& what) {
    std::istringstream ss(text);
    double v;
    std::string rest;
    if (!(ss >> v) || (ss >> rest) || !std::isfinite(v))
        throw Error(what + ": expected a number, got '" + text + "'");
    return v;
}

}  // namespace screenlit
