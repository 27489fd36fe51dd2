// SPDX-License-Identifier: MIT
// A synthetic full-layout .rexr for the tests that need a real file but no fit (test_threads,
// test_view): smooth, spatially varying coefficients (half), tilted normals, a varying albedo.
#pragma once

#include <cmath>
#include <string>

#include "screenlit/rexr.h"

namespace screenlit {

inline void WriteSmoothRexr(const std::string& path, int width, int height, int order) {
    RexrHeader h;
    h.width = width;
    h.height = height;
    h.order = order;
    h.light_directions = {Vec3(0, 0, 1), Normalize(Vec3(0.4, 0.1, 0.9)), Normalize(Vec3(-0.3, 0.4, 0.85))};
    h.sampled_cone_deg = 35;
    h.blend_width_deg = 15;
    h.default_light = Normalize(Vec3(0.1, 0.2, 1));
    RexrBand b;
    b.Resize(0, h.height, h.width, h.Terms());
    const size_t n = b.Pixels();
    for (int q = 0; q < h.Terms() * 3; ++q)
        for (size_t p = 0; p < n; ++p) {
            const double x = double(p % size_t(h.width)) / h.width, y = double(p / size_t(h.width)) / h.height;
            b.coeff[size_t(q) * n + p] =
                float((q == 0 ? 0.5 : 0.08) * std::sin(3.1 * x * (q + 1) + 2.3 * y) + (q == 0 ? 0.6 : 0.0));
        }
    for (size_t p = 0; p < n; ++p) {
        const double x = double(p % size_t(h.width)) / h.width - 0.5, y = double(p / size_t(h.width)) / h.height - 0.5;
        const Vec3 nn = Normalize(Vec3(x, -y, 1.0));
        b.normal[p] = float(nn.x);
        b.normal[n + p] = float(nn.y);
        b.normal[2 * n + p] = float(nn.z);
        for (int c = 0; c < 3; ++c) {
            b.albedo[c * n + p] = float(0.3 + 0.2 * c + 0.1 * x);
            b.preview[c * n + p] = float(0.4 + 0.1 * y);
        }
    }
    RexrWriter w(path, h, true);
    w.WriteBand(b);
    w.Finish();
}

}  // namespace screenlit
