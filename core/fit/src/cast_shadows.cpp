// SPDX-License-Identifier: MIT
#include "cast_shadows.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

#include "screenlit/error.h"
#include "screenlit/horizon.h"
#include "screenlit/shape.h"

namespace screenlit {

namespace {

int64_t Side(int64_t n, int L) { return (n + (int64_t(1) << L) - 1) >> L; }

}  // namespace

ShadowCheckPlan MakeShadowCheckPlan(const RexrHeader& hdr) {
    ShadowCheckPlan p;
    if (hdr.horizon_azimuths <= 0 || hdr.light_directions.empty())
        return p;
    const int L = RexrHorizonLevel(hdr.width, hdr.height);
    const int64_t gw = Side(hdr.width, L), gh = Side(hdr.height, L);
    int s = 1;
    while (((gw + s - 1) / s) * ((gh + s - 1) / s) > kShadowCheckPixels)
        ++s;
    p.stride = s << L;
    // The lights of lowest elevation: where the photos have most cast shadows.
    const std::vector<Vec3>& d = hdr.light_directions;
    std::vector<int> order(d.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return d[size_t(a)].z < d[size_t(b)].z; });
    const size_t M = std::clamp<size_t>(d.size() / 5, std::min<size_t>(4, d.size()), 8);
    p.lights.assign(order.begin(), order.begin() + long(M));
    return p;
}

CastShadowBuilder::CastShadowBuilder(const RexrHeader& hdr) : m_hdr(hdr), m_plan(MakeShadowCheckPlan(hdr)) {
    const int L = RexrHorizonLevel(hdr.width, hdr.height);
    m_gw = int(Side(hdr.width, L));
    m_gh = int(Side(hdr.height, L));
    const size_t G = size_t(m_gw) * m_gh;
    m_nsum.assign(3 * G, 0.0f);
    m_csum.assign(G, 0.0f);
    m_count.assign(G, 0);
}

void CastShadowBuilder::AddBand(const RexrBand& b, const std::vector<ShadowSample>& samples) {
    const size_t px = b.Pixels();
    if (b.y0 != m_next || b.width != m_hdr.width || b.normal.size() != 3 * px || b.confidence.size() != px)
        throw Error("internal error: cast shadows: bands out of order or without confidence");
    size_t rows_checked = 0;
    for (int r = 0; r < b.rows; ++r)
        rows_checked += m_plan.Row(b.y0 + r) ? 1 : 0;
    if (samples.size() != rows_checked * size_t(m_plan.PerRow(b.width)) * m_plan.lights.size())
        throw Error("internal error: cast shadows: a band's check samples");
    const int L = RexrHorizonLevel(m_hdr.width, m_hdr.height);
    const size_t G = size_t(m_gw) * m_gh;
    for (int r = 0; r < b.rows; ++r) {
        const size_t row = size_t((b.y0 + r) >> L) * m_gw;
        for (int x = 0; x < b.width; ++x) {
            const size_t p = size_t(r) * b.width + x, cell = row + size_t(x >> L);
            const float c = b.confidence[p];
            for (int a = 0; a < 3; ++a)
                m_nsum[size_t(a) * G + cell] += c * b.normal[size_t(a) * px + p];
            m_csum[cell] += c;
            ++m_count[cell];
        }
    }
    m_samples.insert(m_samples.end(), samples.begin(), samples.end());
    // The check pixels' confidence: only where the normal is trusted does Lambert predict a photo.
    for (int r = 0; r < b.rows; ++r)
        if (m_plan.Row(b.y0 + r))
            for (int x = 0; x < b.width; x += m_plan.stride)
                m_check_conf.push_back(b.confidence[size_t(r) * b.width + size_t(x)]);
    m_next += b.rows;
}

CastShadows CastShadowBuilder::Finish() {
    if (m_next != m_hdr.height)
        throw Error("internal error: cast shadows: not every row added");
    CastShadows out;
    const int W = m_gw, H = m_gh, A = m_hdr.horizon_azimuths;
    const size_t G = size_t(W) * H;
    // The grid: each cell's confidence-weighted mean normal and its mean confidence.
    NormalField f;
    f.width = W;
    f.height = H;
    f.n.assign(3 * G, std::nanf(""));
    std::vector<float> conf(G, 0.0f);
    size_t trusted = 0;
    for (size_t i = 0; i < G; ++i) {
        const double x = m_nsum[i], y = m_nsum[G + i], z = m_nsum[2 * G + i], len = std::sqrt(x * x + y * y + z * z);
        if (len > 1e-12)
            for (int a = 0; a < 3; ++a)
                f.n[size_t(a) * G + i] = float(m_nsum[size_t(a) * G + i] / len);
        conf[i] = m_count[i] ? m_csum[i] / float(m_count[i]) : 0.0f;
        trusted += conf[i] >= kMaskConfidence ? 1 : 0;
    }
    m_nsum = {};
    m_csum = {};
    if (trusted == 0) {
        out.note = "none: no normal is trusted (their confidence is below 0.1 everywhere), so no height casts a shadow";
        return out;
    }
    // The trusted height: the objects alone (the background their plane), weighted by confidence.
    ShapeOptions opt;
    opt.confidence = conf;
    opt.mask = ConfidenceMask(conf, W, H, nullptr);
    size_t in = 0;
    for (uint8_t m : opt.mask)
        in += m;
    out.object_fraction = opt.mask.empty() ? 1.0 : double(in) / double(G);
    std::vector<float> z;
    try {
        z = IntegrateNormals(f, opt);
    } catch (const Error& e) {
        out.note = std::string("none: the height could not be integrated (") + e.what() + ")";
        return out;
    }
    f = NormalField();
    std::vector<uint8_t> codes(G * size_t(A), 0);
    HorizonMap(z.data(), W, H, A, kHorizonTolerancePx, codes.data());
    z = {};
    // The check: at the lowest sampled lights, do the shadows explain the photos better than
    // Lambert without them, where they darken anything?
    const int L = RexrHorizonLevel(m_hdr.width, m_hdr.height);
    const double B = double(1 << L);
    const size_t M = m_plan.lights.size(), per_row = size_t(m_plan.PerRow(m_hdr.width));
    double with = 0.0, without = 0.0;
    std::vector<double> delta;  // per shadowed sample: its square error with shadows less without
    size_t k = 0, shadowed = 0, pixel = 0;
    auto code = [&](int a, int gx, int gy) {
        return float(codes[size_t(a) * G + size_t(std::clamp(gy, 0, H - 1)) * W + size_t(std::clamp(gx, 0, W - 1))]);
    };
    for (int y = 0; y < m_hdr.height; ++y) {
        if (!m_plan.Row(y))
            continue;
        // The horizon at the pixel as a reader gives it: bilinear on the grid, the edge repeated.
        const double gy = (y + 0.5) / B - 0.5, fy = std::floor(gy);
        const float ty = gy < 0 ? 0.0f : float(gy - fy);
        for (size_t j = 0; j < per_row; ++j, ++pixel) {
            const int x = int(j) * m_plan.stride;
            if (m_check_conf[pixel] < kMaskConfidence) {  // an untrusted pixel (dark cloth): no evidence
                k += M;
                continue;
            }
            const double gx = (x + 0.5) / B - 0.5, fx = std::floor(gx);
            const float tx = gx < 0 ? 0.0f : float(gx - fx);
            const int x0 = int(fx), y0 = int(fy);
            for (size_t m = 0; m < M; ++m, ++k) {
                const ShadowSample& s = m_samples[k];
                const ShadowLookup lk =
                    LookupShadow(Vec3(s.dir[0], s.dir[1], s.dir[2]), A, m_hdr.shadow_softness_deg);
                float hz[2];
                for (int q = 0; q < 2; ++q) {
                    const int a = q ? lk.a1 : lk.a0;
                    const float top = code(a, x0, y0) + tx * (code(a, x0 + 1, y0) - code(a, x0, y0));
                    const float bot = code(a, x0, y0 + 1) + tx * (code(a, x0 + 1, y0 + 1) - code(a, x0, y0 + 1));
                    hz[q] = float(kHorizonStepDeg) * (top + ty * (bot - top));
                }
                // ShadowVisibility's ramp, on the two azimuths' horizons at this pixel.
                const float hor = (1.0f - lk.t) * hz[0] + lk.t * hz[1];
                const float v = lk.overhead ? 1.0f
                                            : std::clamp((lk.elevation_deg - hor) / lk.softness_deg + 0.5f, 0.0f, 1.0f);
                if (!(v < 1.0f))
                    continue;
                ++shadowed;
                const double dw = double(s.photo) - v * double(s.lambert), dn = double(s.photo) - double(s.lambert);
                with += dw * dw;
                without += dn * dn;
                delta.push_back(dw * dw - dn * dn);
            }
        }
    }
    out.shadowed = shadowed;
    out.error_with = shadowed ? 255.0 * std::sqrt(with / double(shadowed)) : 0.0;
    out.error_without = shadowed ? 255.0 * std::sqrt(without / double(shadowed)) : 0.0;
    const double zen = M ? ZenithDeg(m_hdr.light_directions[size_t(m_plan.lights.back())]) : 0.0;
    // Is the difference more than its noise? The sum of the per-sample differences against twice
    // its standard error; with fewer than 30 shadowed samples the photos cannot tell.
    const double sum = with - without;
    double var = 0.0;
    const double mean = delta.empty() ? 0.0 : sum / double(delta.size());
    for (double d : delta)
        var += (d - mean) * (d - mean);
    const double se = delta.size() > 1 ? std::sqrt(var * double(delta.size()) / double(delta.size() - 1)) : 0.0;
    const bool conclusive = shadowed >= 30 && std::fabs(sum) > 2.0 * se;
    char buf[480];
    if (!conclusive) {
        // The photos can neither confirm nor refute them: the trusted height decides.
        std::snprintf(buf, sizeof buf,
                      "stored: at the %zu lowest sampled lights (zenith >= %.0f deg) the shadows darken %zu check samples, "
                      "too few or too evenly for the photos to tell (error %.2f with, %.2f without, 0-255); from the "
                      "height trusted on %.0f %% of the image",
                      M, zen, shadowed, out.error_with, out.error_without, 100.0 * out.object_fraction);
        out.note = buf;
        out.codes = std::move(codes);
        return out;
    }
    const bool keep = sum < 0.0;
    std::snprintf(buf, sizeof buf,
                  "%s: at the %zu lowest sampled lights (zenith >= %.0f deg) the shadows %s the error of the %zu samples "
                  "they darken from %.2f to %.2f (0-255); height trusted on %.0f %% of the image",
                  keep ? "stored" : "none", M, zen, keep ? "lower" : "would raise", shadowed, out.error_without,
                  out.error_with, 100.0 * out.object_fraction);
    out.note = buf;
    if (keep)
        out.codes = std::move(codes);
    return out;
}

}  // namespace screenlit
