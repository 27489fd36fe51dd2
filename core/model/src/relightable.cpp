// SPDX-License-Identifier: MIT
#include "screenlit/relightable.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "screenlit/error.h"
#include "screenlit/hsh.h"

namespace screenlit {

namespace {

// A side of n pixels at level L of a 2×2 pyramid: ceil(n / 2^L).
int64_t LevelSide(int64_t n, int L) { return (n + (int64_t(1) << L) - 1) >> L; }

}  // namespace

void RexrBand::Resize(int y0_, int rows_, int width_, int terms_, int components_, unsigned parts, int azimuths_) {
    y0 = y0_;
    rows = rows_;
    width = width_;
    terms = terms_;
    components = components_;
    const size_t n = Pixels();
    auto size = [](std::vector<float>& v, bool on, size_t count) {
        if (on)
            v.resize(count);
        else
            v.clear();  // keeps its capacity for the next band
    };
    const bool planes_on = (parts & kPartPlanes) && components > 0;
    size(coeff, parts & kPartCoefficients, n * 3 * size_t(terms));
    size(planes, planes_on, n * size_t(components));
    size(normal, parts & kPartNormal, n * 3);
    size(albedo, (parts & kPartAlbedo) || planes_on, n * 3);
    size(preview, parts & kPartPreview, n * 3);
    size(height, parts & kPartHeight, n);
    size(confidence, parts & kPartConfidence, n);
    size(reflectance, parts & kPartReflectance, n * 4);
    azimuths = (parts & kPartHorizon) ? azimuths_ : 0;
    size(horizon, azimuths > 0, n * size_t(azimuths));
}

int RexrHorizonLevel(int width, int height) {
    int L = 0;
    while (L < 16 && LevelSide(width, L) * LevelSide(height, L) > kRexrHorizonPixels)
        ++L;
    return L;
}

int RexrOverviewLevel(int width, int height) {
    const int side = std::max(width, height);
    if (side <= kRexrOverviewSide)
        return 0;
    int L = 2;
    while (LevelSide(side, L) > kRexrOverviewSide)
        ++L;
    return L;
}

void RelightableReader::ReadOverview(RexrBand&, unsigned) {
    throw Error("internal error: this relightable has no overview");
}

namespace {

// relight's rti.cpp lightWeightsRbf: Gaussian weights exp(−|l − l_i|²/σ²) over the file's
// light samples, normalised, those ≤ 1/1000 dropped and the rest normalised again.
void RbfBasis(const TabulatedLightBasis& t, Vec3 l, double* w) {
    const double radius = 1.0 / (t.sigma * t.sigma);
    std::vector<std::pair<int, double>> g(t.lights.size());
    double total = 0.0;
    for (size_t i = 0; i < t.lights.size(); ++i) {
        const Vec3 d = l - t.lights[i];
        g[i] = {int(i), std::exp(-radius * Dot(d, d))};
        total += g[i].second;
    }
    double kept = 0.0;
    size_t n = 0;
    for (auto& e : g)
        if (total > 0.0 && (e.second /= total) > 0.001) {
            g[n++] = e;
            kept += e.second;
        }
    g.resize(n);
    const int P = t.planes + 1, S = t.samples;
    for (int p = 0; p < P; ++p)
        for (int k = 0; k < 3; ++k) {
            double v = 0.0;
            for (const auto& e : g)
                v += e.second / kept * double(t.values[(size_t(p) * S + size_t(e.first)) * 3 + size_t(k)]);
            w[p * 3 + k] = v;
        }
}

// relight's lightWeightsBilinear: the octahedral map of l rotated by 45° onto a res × res grid,
// bilinear between the four samples around it (the last cell extrapolates at the border).
void BilinearBasis(const TabulatedLightBasis& t, Vec3 l, double* w) {
    const int res = t.resolution;
    const double s = std::fabs(l.x) + std::fabs(l.y) + std::fabs(l.z);
    const double x = ((l.x + l.y) / s + 1.0) / 2.0 * (res - 1.0), y = ((l.y - l.x) / s + 1.0) / 2.0 * (res - 1.0);
    const int sx = std::min(res - 2, std::max(0, int(std::floor(x)))), sy = std::min(res - 2, std::max(0, int(std::floor(y))));
    const double dx = x - sx, dy = y - sy;
    const double f[4] = {(1 - dx) * (1 - dy), dx * (1 - dy), (1 - dx) * dy, dx * dy};
    const int at[4] = {sx + sy * res, sx + 1 + sy * res, sx + (sy + 1) * res, sx + 1 + (sy + 1) * res};
    const int P = t.planes + 1, S = t.samples;
    for (int p = 0; p < P; ++p)
        for (int k = 0; k < 3; ++k) {
            double v = 0.0;
            for (int c = 0; c < 4; ++c)
                v += f[c] * double(t.values[(size_t(p) * S + size_t(at[c])) * 3 + size_t(k)]);
            w[p * 3 + k] = v;
        }
}

}  // namespace

void ModelBasis(const RexrHeader& h, Vec3 l, double* w) {
    l = Normalize(l);
    if (h.basis == "rbf" || h.basis == "bilinear") {
        // relight evaluates its bases at (lx, ly, sqrt(1 − lx² − ly²)): the upper hemisphere.
        l.z = std::fabs(l.z);
        return h.basis == "rbf" ? RbfBasis(h.table, l, w) : BilinearBasis(h.table, l, w);
    }
    if (h.basis == "ptm") {
        // RTIViewer evalPoly: (lu, lv) = (lx, ly) of the unit light vector.
        const double u = l.x, v = l.y;
        w[0] = u * u;
        w[1] = v * v;
        w[2] = u * v;
        w[3] = u;
        w[4] = v;
        w[5] = 1.0;
        return;
    }
    HshBasis(h.order, l, w);
}

}  // namespace screenlit
