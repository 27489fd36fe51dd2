// SPDX-License-Identifier: MIT
#include "screenlit/horizon.h"

#include <algorithm>
#include <cmath>

#include "parallel.h"

namespace screenlit {

namespace {

struct Pt {
    double s, z;
};

// Slope from q to p (p.s > q.s).
inline double Slope(const Pt& q, const Pt& p) { return (p.z - q.z) / (p.s - q.s); }

}  // namespace

void HorizonMap(const float* z, int W, int H, int azimuths, double tol, uint8_t* out) {
    const size_t N = size_t(W) * H;
    for (int a = 0; a < azimuths; ++a) {
        const double phi = 2.0 * kPi * a / azimuths;
        // Image coordinates: columns to the right, rows down (y up in the light's frame).
        double dx = std::cos(phi), dy = -std::sin(phi);
        if (std::fabs(dx) < 1e-12) dx = 0.0;
        if (std::fabs(dy) < 1e-12) dy = 0.0;
        const bool by_column = std::fabs(dx) >= std::fabs(dy);
        // Major axis: M cells (columns or rows), the line advancing one cell per step, moving
        // `m` cells on the minor axis (Mn cells) per step; a step is `len` pixels long.
        const int M = by_column ? W : H, Mn = by_column ? H : W;
        const double major = by_column ? dx : dy, minor = by_column ? dy : dx;
        const int sgn = major > 0 ? 1 : -1;
        const double m = minor / std::fabs(major), len = 1.0 / std::fabs(major);
        // Step k = i·sgn at major index i; the minor offset round(m·k) does not depend on the line.
        std::vector<int> R(static_cast<size_t>(M));
        int rmin = 0, rmax = 0;
        for (int i = 0; i < M; ++i) {
            R[size_t(i)] = int(std::lround(m * double(i * sgn)));
            rmin = std::min(rmin, R[size_t(i)]);
            rmax = std::max(rmax, R[size_t(i)]);
        }
        uint8_t* o = out + size_t(a) * N;
        // Line c holds the cells (i, c + R[i]); every pixel lies on exactly one line.
        ParallelFor(int64_t(-rmax), int64_t(Mn - rmin), [&](int64_t c) {
            thread_local std::vector<Pt> hull;
            hull.clear();
            // From the far end (ahead, in the azimuth's direction) back: the hull holds the
            // points ahead of the current one.
            for (int step = 0; step < M; ++step) {
                const int i = sgn > 0 ? M - 1 - step : step;
                const int64_t j = c + R[size_t(i)];
                if (j < 0 || j >= Mn)
                    continue;
                const size_t px = by_column ? size_t(j) * W + size_t(i) : size_t(i) * W + size_t(j);
                const Pt p{double(i * sgn) * len, double(z[px])};
                double best = 0.0;  // tan of the horizon; below 0 is stored as 0
                if (!hull.empty() && std::isfinite(p.z)) {
                    // The hull's slopes from the raised point are unimodal along it (nearest at the
                    // back): binary search for the tangent.
                    const Pt q{p.s, p.z + tol};
                    size_t lo = 0, hi = hull.size() - 1;  // indices from the back
                    auto at = [&](size_t k) { return Slope(q, hull[hull.size() - 1 - k]); };
                    while (lo < hi) {
                        const size_t mid = (lo + hi) / 2;
                        if (at(mid) < at(mid + 1))
                            lo = mid + 1;
                        else
                            hi = mid;
                    }
                    best = std::max(best, at(lo));
                }
                const double deg = std::atan(best) * (180.0 / kPi);
                o[px] = uint8_t(std::min(std::lround(deg / kHorizonStepDeg), long(90.0 / kHorizonStepDeg) - 1));
                if (!std::isfinite(p.z))
                    continue;
                while (hull.size() >= 2 && Slope(p, hull[hull.size() - 1]) <= Slope(p, hull[hull.size() - 2]))
                    hull.pop_back();
                hull.push_back(p);
            }
        });
    }
}

ShadowLookup LookupShadow(Vec3 l, int azimuths, double softness_deg) {
    ShadowLookup s;
    s.softness_deg = float(softness_deg);
    const double hor = std::sqrt(l.x * l.x + l.y * l.y);
    if (azimuths <= 0 || hor <= 1e-9 * std::fabs(l.z))
        return s;
    s.overhead = false;
    double phi = std::atan2(l.y, l.x);
    if (phi < 0.0)
        phi += 2.0 * kPi;
    const double f = phi / (2.0 * kPi) * azimuths;
    s.a0 = int(f) % azimuths;
    s.a1 = (s.a0 + 1) % azimuths;
    s.t = float(f - std::floor(f));
    s.elevation_deg = float(std::atan2(l.z, hor) * (180.0 / kPi));
    return s;
}

}  // namespace screenlit
