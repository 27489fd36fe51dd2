// SPDX-License-Identifier: MIT
#include "screenlit/relight.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/sampled_region.h"

namespace screenlit {

RelightMode ParseRelightMode(const std::string& name) {
    if (name == "relit") return RelightMode::Relit;
    if (name == "hsh") return RelightMode::Hsh;
    if (name == "lambert") return RelightMode::Lambert;
    if (name == "normal") return RelightMode::Normal;
    if (name == "albedo") return RelightMode::Albedo;
    throw Error("unknown mode '" + name + "' (known: relit, hsh, lambert, normal, albedo)");
}

const char* RelightModeName(RelightMode m) {
    switch (m) {
    case RelightMode::Relit: return "relit";
    case RelightMode::Hsh: return "hsh";
    case RelightMode::Lambert: return "lambert";
    case RelightMode::Normal: return "normal";
    case RelightMode::Albedo: break;
    }
    return "albedo";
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

double BlendAlpha(const RexrHeader& h, Vec3 l) {
    const double beyond = h.sampled_hull.empty() ? ZenithDeg(Normalize(l)) - h.sampled_cone_deg
                                                 : HullDistanceDeg(h.sampled_hull, l);
    if (beyond <= 0.0)
        return 0.0;
    if (h.blend_width_deg <= 0.0)
        return 1.0;
    return std::min(1.0, beyond / h.blend_width_deg);
}

void RelightBand(const RexrHeader& h, const RexrBand& b, Vec3 l, RelightMode mode, double intensity, float* rgb) {
    if (!IsFinite(l) || Length(l) < 1e-9)
        throw Error("light direction must be a non-zero vector");
    l = Normalize(l);
    const size_t px = b.Pixels();
    const int T = b.terms;
    std::vector<double> w(static_cast<size_t>(T));
    ModelBasis(h, l, w.data());
    const bool clamp = h.DisplayEncoded() && mode != RelightMode::Normal;
    double alpha = mode == RelightMode::Lambert ? 1.0 : mode == RelightMode::Hsh ? 0.0 : BlendAlpha(h, l);
    const float fi = float(intensity);
    ParallelFor(0, b.rows, [&](int64_t r) {
        for (int x = 0; x < b.width; ++x) {
            const size_t p = size_t(r) * b.width + x;
            float* out = rgb + p * 3;
            if (mode == RelightMode::Normal) {
                for (int a = 0; a < 3; ++a)
                    out[a] = b.normal[size_t(a) * px + p];
                continue;
            }
            if (mode == RelightMode::Albedo) {
                for (int c = 0; c < 3; ++c)
                    out[c] = clamp ? std::clamp(b.albedo[size_t(c) * px + p], 0.0f, 1.0f) : b.albedo[size_t(c) * px + p];
                continue;
            }
            const double ndl = std::max(0.0, b.normal[p] * l.x + b.normal[px + p] * l.y + b.normal[2 * px + p] * l.z);
            RelitPixel(b, p, w.data(), ndl, alpha, fi, out);
            if (clamp)
                for (int c = 0; c < 3; ++c)
                    out[c] = std::clamp(out[c], 0.0f, 1.0f);
        }
    });
}

std::vector<RelightView> StandardViews(Vec3 light, RelightMode mode) {
    std::vector<RelightView> v{{"light", light, mode}};
    for (int zen : {30, 60})
        for (int az = 0; az < 360; az += 45) {
            const double t = zen * kPi / 180.0, p = az * kPi / 180.0;
            char name[32];
            std::snprintf(name, sizeof name, "az%03d_zen%02d", az, zen);
            v.push_back({name, Vec3(std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)),
                         RelightMode::Relit});
        }
    v.push_back({"normal", light, RelightMode::Normal});
    v.push_back({"albedo", light, RelightMode::Albedo});
    return v;
}

Image RelightFile(RelightableReader& reader, Vec3 l, RelightMode mode, double intensity) {
    const RexrHeader& h = reader.Header();
    Image img(h.width, h.height, 3);
    const int band_rows = 64;
    RexrBand band;
    for (int y0 = 0; y0 < h.height; y0 += band_rows) {
        const int rows = std::min(band_rows, h.height - y0);
        reader.ReadBand(y0, rows, band);
        RelightBand(h, band, l, mode, intensity, &img.pixels[size_t(y0) * h.width * 3]);
    }
    return img;
}

}  // namespace screenlit
