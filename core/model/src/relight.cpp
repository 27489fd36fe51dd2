// SPDX-License-Identifier: MIT
#include "screenlit/relight.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "parallel.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/horizon.h"
#include "screenlit/image_io.h"
#include "screenlit/hsh.h"
#include "screenlit/sampled_region.h"

namespace screenlit {

RelightMode ParseRelightMode(const std::string& name) {
    for (RelightMode m : AllRelightModes())
        if (name == RelightModeName(m))
            return m;
    std::string known;
    for (RelightMode m : AllRelightModes())
        known += (known.empty() ? "" : ", ") + std::string(RelightModeName(m));
    throw Error("unknown mode '" + name + "' (known: " + known + ")");
}

const std::vector<RelightMode>& AllRelightModes() {
    static const std::vector<RelightMode> all{
        RelightMode::Relit,        RelightMode::Hsh,           RelightMode::Lambert,          RelightMode::Brdf,
        RelightMode::Normal,
        RelightMode::Albedo,       RelightMode::Height,        RelightMode::Specular,         RelightMode::DiffuseGain,
        RelightMode::NormalUnsharp, RelightMode::ImageUnsharp, RelightMode::LuminanceUnsharp, RelightMode::CoefficientUnsharp,
        RelightMode::MultiLight};
    return all;
}

void CheckRelightMode(const RexrHeader& h, RelightMode mode, const std::string& path) {
    if (mode == RelightMode::Height && !h.has_height)
        throw Error(path + ": mode height, but this relightable has no height layer (screenlit shape --store adds one)");
}

const char* RelightModeName(RelightMode m) {
    switch (m) {
    case RelightMode::Relit: return "relit";
    case RelightMode::Hsh: return "hsh";
    case RelightMode::Lambert: return "lambert";
    case RelightMode::Brdf: return "brdf";
    case RelightMode::Normal: return "normal";
    case RelightMode::Albedo: return "albedo";
    case RelightMode::Height: return "height";
    case RelightMode::Specular: return "specular";
    case RelightMode::DiffuseGain: return "diffuse-gain";
    case RelightMode::NormalUnsharp: return "normal-unsharp";
    case RelightMode::ImageUnsharp: return "image-unsharp";
    case RelightMode::LuminanceUnsharp: return "luminance-unsharp";
    case RelightMode::CoefficientUnsharp: return "coefficient-unsharp";
    case RelightMode::MultiLight: break;
    }
    return "multi-light";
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

unsigned RelightParts(const RexrHeader& h, Vec3 l, RelightMode mode) {
    const unsigned kPartShadows = h.horizon_azimuths > 0 ? kPartHorizon : 0u;  // cast shadows on Lambert
    // The lobe (files with a reflectance layer) needs the normal and, for its shadows, the horizon.
    const unsigned lobe = ModeAddsLobe(h, mode) ? kPartReflectance | kPartNormal | kPartShadows : 0u;
    return RelightPartsWithoutLobe(h, l, mode) | lobe;
}

unsigned RelightPartsWithoutLobe(const RexrHeader& h, Vec3 l, RelightMode mode) {
    const unsigned kPartShadows = h.horizon_azimuths > 0 ? kPartHorizon : 0u;
    switch (mode) {
    case RelightMode::Normal: return kPartNormal;
    case RelightMode::Albedo: return kPartAlbedo;
    case RelightMode::Height: return kPartHeight;
    case RelightMode::Lambert:
    case RelightMode::Brdf: return kPartNormal | kPartAlbedo | kPartShadows;
    case RelightMode::Hsh: return kPartPlanes;
    case RelightMode::Relit: break;
    default: return kPartPlanes | kPartNormal | kPartAlbedo | kPartShadows;  // the enhancements (relit inside)
    }
    const double alpha = BlendAlpha(h, l);
    if (alpha >= 1.0)
        return kPartNormal | kPartAlbedo | kPartShadows;
    return alpha > 0.0 ? kPartPlanes | kPartNormal | kPartAlbedo | kPartShadows : kPartPlanes;
}

namespace {

// One row of a compact band relit from its planes: every step a loop over x without calls or
// aliasing, so that each vectorises — the planes' weighted sum (one pass per plane, three
// accumulators), the colour χ from the albedo, the blend with Lambert, the interleaving.
void RelightPlanesRow(const RexrHeader& h, const RexrBand& b, size_t row, int K, const float* bw, const float* m,
                      bool need_hsh, bool need_lambert, Vec3 l, const ShadowLookup* shadow, float fa, float fi,
                      bool clamp, float* out) {
    const int W = b.width;
    const size_t px = b.Pixels();
    static thread_local std::vector<float> acc;
    acc.resize(size_t(W) * 3);
    float* __restrict a0 = acc.data();
    float* __restrict a1 = a0 + W;
    float* __restrict a2 = a1 + W;
    const float* __restrict r0 = &b.albedo[row];
    const float* __restrict r1 = &b.albedo[px + row];
    const float* __restrict r2 = &b.albedo[2 * px + row];
    if (need_hsh) {
        std::fill_n(a0, W, m[0]);
        std::fill_n(a1, W, m[1]);
        std::fill_n(a2, W, m[2]);
        for (int k = 0; k < K; ++k) {
            const float* __restrict pk = &b.planes[size_t(k) * px + row];
            const float w0 = bw[k * 3], w1 = bw[k * 3 + 1], w2 = bw[k * 3 + 2];
            for (int x = 0; x < W; ++x) {
                const float v = pk[x];
                a0[x] += v * w0;
                a1[x] += v * w1;
                a2[x] += v * w2;
            }
        }
        // HSH_c = χ_c · acc_c, χ as ChromaFactors computes it (the same operations in order).
        const float eps = h.compact.chroma_epsilon, third = 1.0f / 3.0f;
        for (int x = 0; x < W; ++x) {
            const float p0 = std::max(r0[x], 0.0f), p1 = std::max(r1[x], 0.0f), p2 = std::max(r2[x], 0.0f);
            const float inv = 1.0f / (std::sqrt((p0 * p0 + p1 * p1 + p2 * p2) * third) + eps);
            a0[x] *= (p0 + eps) * inv;
            a1[x] *= (p1 + eps) * inv;
            a2[x] *= (p2 + eps) * inv;
        }
    } else {
        std::fill_n(a0, 3 * size_t(W), 0.0f);
    }
    const float ha = need_hsh ? fi * (1.0f - fa) : 0.0f;
    if (need_lambert) {
        const float* __restrict n0 = &b.normal[row];
        const float* __restrict n1 = &b.normal[px + row];
        const float* __restrict n2 = &b.normal[2 * px + row];
        const float lx = float(l.x), ly = float(l.y), lz = float(l.z), la = fi * fa;
        for (int x = 0; x < W; ++x) {
            float ndl = std::max(n0[x] * lx + n1[x] * ly + n2[x] * lz, 0.0f);
            if (shadow)
                ndl *= ShadowVisibility(*shadow, &b.horizon[row + x], px);
            a0[x] = la * r0[x] * ndl + ha * a0[x];
            a1[x] = la * r1[x] * ndl + ha * a1[x];
            a2[x] = la * r2[x] * ndl + ha * a2[x];
        }
    } else {
        for (int x = 0; x < 3 * W; ++x)
            a0[x] *= ha;
    }
    for (int x = 0; x < W; ++x) {
        out[x * 3] = a0[x];
        out[x * 3 + 1] = a1[x];
        out[x * 3 + 2] = a2[x];
    }
    if (clamp)
        for (int x = 0; x < 3 * W; ++x)
            out[x] = std::clamp(out[x], 0.0f, 1.0f);
}

}  // namespace

void RelightBand(const RexrHeader& h, const RexrBand& b, Vec3 l, RelightMode mode, double intensity, float* rgb) {
    if (!IsFinite(l) || Length(l) < 1e-9)
        throw Error("light direction must be a non-zero vector");
    l = Normalize(l);
    if (IsEnhancement(mode))
        throw Error(std::string("internal error: mode ") + RelightModeName(mode) + " needs a whole region");
    const size_t px = b.Pixels();
    if (mode == RelightMode::Height) {
        // The stored height (docs/shape.md) as a grey image, in its units: data, not light.
        if (!h.has_height || b.height.size() != px)
            throw Error("this relightable has no height layer (screenlit shape --store adds one)");
        for (size_t p = 0; p < px; ++p)
            rgb[p * 3] = rgb[p * 3 + 1] = rgb[p * 3 + 2] = b.height[p];
        return;
    }
    const int T = b.terms;
    std::vector<double> w(static_cast<size_t>(T));
    ModelBasis(h, l, w.data());
    const bool clamp = h.DisplayEncoded() && mode != RelightMode::Normal;
    const double alpha = mode == RelightMode::Lambert || mode == RelightMode::Brdf ? 1.0
                         : mode == RelightMode::Hsh                                  ? 0.0
                                                                                     : BlendAlpha(h, l);
    const bool maps = mode == RelightMode::Normal || mode == RelightMode::Albedo;
    // A compact band is relit from its planes: HSH_c = χ_c·(m_c + Σ_k p_k·b_kc), 3K
    // multiply-adds per pixel instead of expanding 3T coefficients.
    const bool planes = h.Compact() && b.components > 0 && !b.planes.empty();
    const int K = planes ? b.components : 0;
    std::vector<float> bw(size_t(K) * 3);
    float m[3] = {0, 0, 0};
    if (planes) {
        std::vector<double> bd(bw.size());
        double md[3];
        CompactLightWeights(h.compact, T, w.data(), bd.data(), md);
        std::copy(bd.begin(), bd.end(), bw.begin());
        for (int c = 0; c < 3; ++c)
            m[c] = float(md[c]);
    }
    const bool need_lambert = !maps && alpha > 0.0, need_hsh = !maps && alpha < 1.0;
    if ((need_lambert || mode == RelightMode::Albedo) && b.albedo.size() != 3 * px)
        throw Error("internal error: relighting a band without its albedo");
    if ((need_lambert || mode == RelightMode::Normal) && b.normal.size() != 3 * px)
        throw Error("internal error: relighting a band without its normal");
    if (need_hsh && !planes && b.coeff.size() != size_t(T) * 3 * px)
        throw Error("internal error: relighting a band without its coefficients");
    const float fi = float(intensity), fa = float(alpha);
    // Cast shadows on the Lambertian term, from the band's horizon part (files that have one).
    const ShadowLookup sl = LookupShadow(l, b.azimuths, h.shadow_softness_deg);
    const bool lobes = ModeAddsLobe(h, mode) && b.reflectance.size() == 4 * px;
    if (lobes && b.normal.size() != 3 * px)
        throw Error("internal error: relighting a band's lobes without its normal");
    const bool shadows = b.azimuths > 0 && b.horizon.size() == px * size_t(b.azimuths) && !sl.overhead;
    const ShadowLookup* shadow = need_lambert && shadows ? &sl : nullptr;
    // The lobe: k_s·lobe(l), shadowed as the Lambertian term is (after the clamp of a display file:
    // lobes come only from fits, which are linear).
    auto add_lobes = [&](size_t row, float* out) {
        for (int x = 0; x < b.width; ++x) {
            const size_t p = row + size_t(x);
            if (!(b.reflectance[3 * px + p] > 0.0f))
                continue;
            const double vis = shadows ? ShadowVisibility(sl, &b.horizon[p], px) : 1.0;
            AddLobe(b, p, l, intensity * vis, out + x * 3);
        }
    };
    ParallelFor(0, b.rows, [&](int64_t r) {
        const size_t row = size_t(r) * b.width;
        float* out = rgb + row * 3;
        if (mode == RelightMode::Normal || mode == RelightMode::Albedo) {
            const std::vector<float>& src = mode == RelightMode::Normal ? b.normal : b.albedo;
            for (int x = 0; x < b.width; ++x)
                for (int c = 0; c < 3; ++c) {
                    const float v = src[size_t(c) * px + row + x];
                    out[x * 3 + c] = clamp ? std::clamp(v, 0.0f, 1.0f) : v;
                }
            return;
        }
        if (planes) {
            RelightPlanesRow(h, b, row, K, bw.data(), m, need_hsh, need_lambert, l, shadow, fa, fi, clamp, out);
            if (lobes)
                add_lobes(row, out);
            return;
        }
        for (int x = 0; x < b.width; ++x) {
            const size_t p = row + x;
            double ndl = need_lambert ? std::max(0.0, b.normal[p] * l.x + b.normal[px + p] * l.y +
                                                          b.normal[2 * px + p] * l.z)
                                      : 0.0;
            if (shadow)
                ndl *= ShadowVisibility(*shadow, &b.horizon[p], px);
            RelitPixel(b, p, w.data(), ndl, alpha, fi, out + x * 3);
            if (clamp)
                for (int c = 0; c < 3; ++c)
                    out[x * 3 + c] = std::clamp(out[x * 3 + c], 0.0f, 1.0f);
        }
        if (lobes)
            add_lobes(row, out);
    });
}

unsigned ParseViewSet(const std::string& text, const std::string& what) {
    unsigned set = kViewLight;
    std::string item;
    std::istringstream ss(text);
    bool any = false;
    while (std::getline(ss, item, ',')) {
        any = true;
        if (item == "all")
            set |= kViewAll;
        else if (item == "sweep")
            set |= kViewSweep;
        else if (item == "normal")
            set |= kViewNormal;
        else if (item == "albedo")
            set |= kViewAlbedo;
        else if (item != "light")
            throw Error(what + ": unknown view '" + item + "' (light, all, or a list of sweep, normal, albedo)");
    }
    if (!any)
        throw Error(what + ": empty (light, all, or a list of sweep, normal, albedo)");
    return set;
}

std::vector<RelightView> StandardViews(Vec3 light, RelightMode mode, unsigned set) {
    std::vector<RelightView> v{{"light", light, mode}};
    for (int zen : {30, 60})
        for (int az = 0; az < 360 && (set & kViewSweep); az += 45) {
            const double t = zen * kPi / 180.0, p = az * kPi / 180.0;
            char name[32];
            std::snprintf(name, sizeof name, "az%03d_zen%02d", az, zen);
            v.push_back({name, Vec3(std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)),
                         RelightMode::Relit});
        }
    if (set & kViewNormal)
        v.push_back({"normal", light, RelightMode::Normal});
    if (set & kViewAlbedo)
        v.push_back({"albedo", light, RelightMode::Albedo});
    return v;
}

void EncodeForDisplay(const RexrHeader& h, RelightMode mode, float* rgb, size_t values) {
    if (mode == RelightMode::Height && values > 0) {
        // Heights for the eye: the range stretched to 0..1.
        const auto mm = std::minmax_element(rgb, rgb + values);
        const float lo = *mm.first, span = std::max(1e-12f, *mm.second - *mm.first);
        for (size_t i = 0; i < values; ++i)
            rgb[i] = (rgb[i] - lo) / span;
        return;
    }
    for (size_t i = 0; i < values; ++i) {
        const float v = rgb[i];
        rgb[i] = mode == RelightMode::Normal ? std::clamp(0.5f * (v + 1.0f), 0.0f, 1.0f)
                 : h.DisplayEncoded()        ? std::clamp(v, 0.0f, 1.0f)
                                             : LinearToSrgb(v);
    }
}

namespace {

inline uint8_t Code8(float v) { return uint8_t(std::clamp(v, 0.0f, 1.0f) * 255.0f + 0.5f); }

// The sRGB codes without a pow per value: thresholds[k] is the smallest linear value whose
// code is ≥ k + 1 (bisection on LinearToSrgb itself, so the codes are exactly
// Code8(LinearToSrgb(v))); a 2¹⁶-bucket table over [0, 1] holds each bucket's first code and
// the one threshold inside it, if any (codes change at most once a bucket: the steepest
// stretch, 12.92 × 255 codes per unit, is a code per 3·10⁻⁴, a bucket 1.5·10⁻⁵).
struct SrgbTable {
    static constexpr int kBuckets = 1 << 16;
    std::vector<uint8_t> code;
    std::vector<float> next;  // the threshold of code + 1 within the bucket, else 2
    SrgbTable() : code(kBuckets + 1), next(kBuckets + 1, 2.0f) {
        std::vector<float> th(255);
        for (int k = 0; k < 255; ++k) {
            float lo = 0.0f, hi = 1.0f;
            for (int it = 0; it < 60; ++it) {
                const float mid = 0.5f * (lo + hi);
                if (mid == lo || mid == hi)
                    break;
                (Code8(LinearToSrgb(mid)) >= k + 1 ? hi : lo) = mid;
            }
            th[size_t(k)] = hi;
        }
        for (int i = 0; i <= kBuckets; ++i) {
            const float start = float(i) / kBuckets, end = float(i + 1) / kBuckets;
            const int c = int(std::upper_bound(th.begin(), th.end(), start) - th.begin());
            code[size_t(i)] = uint8_t(c);
            if (c < 255 && th[size_t(c)] < end)
                next[size_t(i)] = th[size_t(c)];
        }
    }
    uint8_t operator()(float v) const {
        if (!(v > 0.0f))
            return 0;
        if (v >= 1.0f)
            return 255;
        const size_t i = size_t(v * kBuckets);
        return uint8_t(code[i] + (v >= next[i] ? 1 : 0));
    }
};

}  // namespace

void EncodeForDisplay8(const RexrHeader& h, RelightMode mode, const float* rgb, size_t pixels, uint8_t* rgba) {
    const bool srgb = mode != RelightMode::Normal && mode != RelightMode::Height && !h.DisplayEncoded();
    if (!srgb) {
        std::vector<float> tmp(rgb, rgb + pixels * 3);
        EncodeForDisplay(h, mode, tmp.data(), tmp.size());
        for (size_t i = 0; i < pixels; ++i) {
            for (int c = 0; c < 3; ++c)
                rgba[i * 4 + c] = Code8(tmp[i * 3 + c]);
            rgba[i * 4 + 3] = 255;
        }
        return;
    }
    static const SrgbTable table;
    ParallelFor(0, int64_t((pixels + 4095) / 4096), [&](int64_t b) {
        for (size_t i = size_t(b) * 4096; i < std::min(pixels, size_t(b + 1) * 4096); ++i) {
            for (int c = 0; c < 3; ++c) {
                rgba[i * 4 + c] = table(rgb[i * 3 + c]);
            }
            rgba[i * 4 + 3] = 255;
        }
    });
}


}  // namespace screenlit
