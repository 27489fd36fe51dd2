// SPDX-License-Identifier: MIT
#include "screenlit/relightable.h"

#include <algorithm>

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

void ModelBasis(const RexrHeader& h, Vec3 l, double* w) {
    l = Normalize(l);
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
