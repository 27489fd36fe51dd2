// SPDX-License-Identifier: MIT
#include "screenlit/sampled_region.h"

#include <algorithm>
#include <cmath>

namespace screenlit {

namespace {

constexpr double kDeg = 180.0 / kPi;

// Angle (degrees) from l to the great-circle arc a→b (shorter arc).
double ArcDistanceDeg(Vec3 l, Vec3 a, Vec3 b) {
    const Vec3 axb = Cross(a, b);
    const double len = Length(axb);
    double best = std::min(AngleDeg(l, a), AngleDeg(l, b));
    if (len < 1e-12)
        return best;
    const Vec3 n = axb / len;
    const Vec3 q = l - n * Dot(l, n);  // l projected onto the circle's plane
    if (Length(q) < 1e-12)
        return 90.0;
    // q's direction lies on the arc when it is between a and b.
    if (Dot(Cross(a, q), n) >= 0.0 && Dot(Cross(q, b), n) >= 0.0)
        best = std::min(best, std::asin(std::min(1.0, std::fabs(Dot(l, n)))) * kDeg);
    return best;
}

}  // namespace

std::vector<Vec3> SphericalHull(const std::vector<Vec3>& dirs) {
    std::vector<Vec3> u;
    Vec3 mean;
    for (const Vec3& d : dirs)
        if (IsFinite(d) && Length(d) > 1e-12) {
            u.push_back(Normalize(d));
            mean += u.back();
        }
    if (u.empty() || Length(mean) < 1e-9)
        return {};
    const Vec3 c = Normalize(mean);
    for (const Vec3& d : u)
        if (Dot(d, c) < std::cos(85.0 / kDeg))
            return {};
    // Tangent basis at c; gnomonic projection maps great circles to lines.
    const Vec3 e1 = Normalize(std::fabs(c.x) < 0.9 ? Cross(Vec3(1, 0, 0), c) : Cross(Vec3(0, 1, 0), c));
    const Vec3 e2 = Cross(c, e1);
    struct P {
        double x, y;
        size_t i;
    };
    std::vector<P> pts;
    for (size_t i = 0; i < u.size(); ++i)
        pts.push_back({Dot(u[i], e1) / Dot(u[i], c), Dot(u[i], e2) / Dot(u[i], c), i});
    std::sort(pts.begin(), pts.end(), [](const P& a, const P& b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
    // Andrew's monotone chain: counter-clockwise in (e1, e2), i.e. seen from outside.
    auto cross = [](const P& o, const P& a, const P& b) { return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x); };
    std::vector<P> h(2 * pts.size());
    size_t k = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
        while (k >= 2 && cross(h[k - 2], h[k - 1], pts[i]) <= 1e-12)
            --k;
        h[k++] = pts[i];
    }
    for (size_t i = pts.size() - 1, t = k + 1; i-- > 0;) {
        while (k >= t && cross(h[k - 2], h[k - 1], pts[i]) <= 1e-12)
            --k;
        h[k++] = pts[i];
    }
    if (k > 1)
        --k;  // the last point repeats the first
    std::vector<Vec3> out;
    for (size_t i = 0; i < k; ++i)
        if (out.empty() || AngleDeg(out.back(), u[h[i].i]) > 1e-9)
            out.push_back(u[h[i].i]);
    return out;
}

double HullDistanceDeg(const std::vector<Vec3>& hull, Vec3 l) {
    if (hull.empty() || !IsFinite(l) || Length(l) < 1e-12)
        return 180.0;
    l = Normalize(l);
    const size_t m = hull.size();
    if (m == 1)
        return AngleDeg(l, hull[0]);
    if (m == 2)
        return ArcDistanceDeg(l, hull[0], hull[1]);
    bool inside = true;
    for (size_t i = 0; i < m && inside; ++i)
        inside = Dot(Cross(hull[i], hull[(i + 1) % m]), l) >= 0.0;
    if (inside)
        return 0.0;
    double best = 180.0;
    for (size_t i = 0; i < m; ++i)
        best = std::min(best, ArcDistanceDeg(l, hull[i], hull[(i + 1) % m]));
    return best;
}

}  // namespace screenlit
