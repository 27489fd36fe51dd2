// SPDX-License-Identifier: MIT
// The enhancement modes against closed forms, on a Lambertian region (a header whose sampled
// region is empty, so that relit = ρ·max(n·l, 0) for every light); their
// parameters' ranges; the viewer's 8-bit sRGB table against the formula it replaces.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "screenlit/enhance.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/render.h"

using namespace screenlit;

namespace {

// A W×H full-layout order-1 band (coefficients unused: relit is pure Lambert, α = 1).
struct Region {
    RexrHeader h;
    RexrBand b;
    Region(int W, int H) {
        h.width = W;
        h.height = H;
        h.order = 1;
        h.sampled_cone_deg = -1.0;  // no sampled region at all: α = 1 for every light, the zenith too
        h.blend_width_deg = 0.0;
        b.Resize(0, H, W, h.Terms(), 0, kPartCoefficients | kPartNormal | kPartAlbedo);
        std::fill(b.coeff.begin(), b.coeff.end(), 0.0f);
        for (size_t i = 0; i < b.Pixels(); ++i) {
            b.normal[i] = 0.0f;
            b.normal[b.Pixels() + i] = 0.0f;
            b.normal[2 * b.Pixels() + i] = 1.0f;
            for (int c = 0; c < 3; ++c)
                b.albedo[size_t(c) * b.Pixels() + i] = 0.5f;
        }
    }
    void Normal(size_t i, Vec3 n) {
        n = Normalize(n);
        b.normal[i] = float(n.x);
        b.normal[b.Pixels() + i] = float(n.y);
        b.normal[2 * b.Pixels() + i] = float(n.z);
    }
    Vec3 N(size_t i) const { return Vec3(b.normal[i], b.normal[b.Pixels() + i], b.normal[2 * b.Pixels() + i]); }
    float Rho(size_t i, int c) const { return b.albedo[size_t(c) * b.Pixels() + i]; }
    std::vector<float> Render(Vec3 l, RelightMode m, const ModeParams& p = ModeParams(), double intensity = 1.0) {
        std::vector<float> rgb(b.Pixels() * 3);
        RelightRegion(h, b, l, m, p, intensity, rgb.data());
        return rgb;
    }
};

// Normals of a sphere cap over the region, albedo varying per channel.
Region SphereRegion(int W, int H) {
    Region r(W, H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const double u = (x + 0.5) / W * 1.6 - 0.8, v = (y + 0.5) / H * 1.6 - 0.8;
            const size_t i = size_t(y) * W + x;
            r.Normal(i, Vec3(u, -v, std::sqrt(std::max(0.05, 1 - u * u - v * v))));
            for (int c = 0; c < 3; ++c)
                r.b.albedo[size_t(c) * r.b.Pixels() + i] = float(0.2 + 0.1 * c + 0.3 * (x % 5) / 4.0);
        }
    return r;
}

}  // namespace

TEST_CASE("enhance: specular enhancement and diffuse gain are their closed forms", "[enhance]") {
    Region r = SphereRegion(40, 30);
    const Vec3 l = Normalize(Vec3(0.4, 0.3, 0.8)), hv = Normalize(l + Vec3(0, 0, 1));
    ModeParams p;
    p.kd = 0.6;
    p.ks = 0.3;
    p.exp = 20;
    const std::vector<float> s = r.Render(l, RelightMode::Specular, p, 2.0);
    p.gain = 3.0;
    const std::vector<float> g = r.Render(l, RelightMode::DiffuseGain, p);
    for (size_t i = 0; i < r.b.Pixels(); i += 7) {
        const Vec3 n = r.N(i);
        const double ndl = std::max(0.0, Dot(n, l));
        for (int c = 0; c < 3; ++c) {
            const double relit = r.Rho(i, c) * ndl;
            const double spec = ndl > 0 ? 0.3 * std::pow(std::max(0.0, Dot(n, hv)), 20.0) : 0.0;
            CHECK(s[i * 3 + c] == Approx(2.0 * (0.6 * relit + spec)).margin(1e-5));
            CHECK(g[i * 3 + c] == Approx(std::max(0.0, r.Rho(i, c) + 3.0 * (relit - r.Rho(i, c)))).margin(1e-5));
        }
    }
}

TEST_CASE("enhance: unsharp masks leave what has no detail alone and sharpen an impulse as their kernels say", "[enhance]") {
    const Vec3 l = Normalize(Vec3(0.3, -0.2, 0.9));
    const int W = 41, H = 33;
    {
        // Constant normals and albedo: every mask is the identity.
        Region r(W, H);
        const std::vector<float> base = r.Render(l, RelightMode::Relit);
        for (RelightMode m : {RelightMode::NormalUnsharp, RelightMode::ImageUnsharp, RelightMode::LuminanceUnsharp,
                              RelightMode::CoefficientUnsharp}) {
            const std::vector<float> e = r.Render(l, m);
            for (size_t i = 0; i < e.size(); ++i)
                REQUIRE(e[i] == Approx(base[i]).margin(1e-6));
        }
    }
    {
        // An albedo ramp (linear in x): box blurs keep it away from the edges, so the image and
        // coefficient masks do too.
        Region r(W, H);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
                for (int c = 0; c < 3; ++c)
                    r.b.albedo[size_t(c) * r.b.Pixels() + size_t(y) * W + x] = float(0.1 + 0.02 * x);
        const std::vector<float> base = r.Render(l, RelightMode::Relit);
        for (RelightMode m : {RelightMode::ImageUnsharp, RelightMode::CoefficientUnsharp}) {
            const std::vector<float> e = r.Render(l, m);
            for (int y = 11; y < H - 11; ++y)
                for (int x = 11; x < W - 11; ++x)
                    for (int c = 0; c < 3; ++c) {
                        const size_t k = (size_t(y) * W + x) * 3 + c;
                        REQUIRE(e[k] == Approx(base[k]).margin(1e-5));
                    }
        }
    }
    {
        // An albedo impulse on black: the coefficient mask's kernel (3×3 box, twice) has 1/9 at its
        // centre, so the peak becomes v·(1 + g·8/9) and its 8 neighbours v·(−g·2/27) (clamped at 0).
        Region r(W, H);
        std::fill(r.b.albedo.begin(), r.b.albedo.end(), 0.0f);
        const size_t c0 = size_t(16) * W + 20;
        for (int c = 0; c < 3; ++c)
            r.b.albedo[size_t(c) * r.b.Pixels() + c0] = 0.9f;
        ModeParams p;
        p.gain = 1.5;
        const std::vector<float> e = r.Render(l, RelightMode::CoefficientUnsharp, p);
        const double v = 0.9 * Dot(Vec3(0, 0, 1), l);
        CHECK(e[c0 * 3] == Approx(v * (1 + 1.5 * 8.0 / 9.0)).margin(1e-5));
        CHECK(e[(c0 + 1) * 3] == Approx(v * (-1.5 * 2.0 / 27.0)).margin(1e-5));
    }
    {
        // A normal step: normal unsharp masking exaggerates the tilt on the step's sides, more
        // with more gain, and the shading it gives follows (n'·l + env)/(n·l + env).
        Region r(W, H);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
                r.Normal(size_t(y) * W + x, x < W / 2 ? Vec3(-0.3, 0, 1) : Vec3(0.3, 0, 1));
        const Vec3 lx = Normalize(Vec3(0.94, 0, 0.34));  // raking: n·l grows with every tilt towards it
        const std::vector<float> base = r.Render(lx, RelightMode::Relit);
        ModeParams p1, p3;
        p1.gain = 1.0;
        p3.gain = 3.0;
        const std::vector<float> e1 = r.Render(lx, RelightMode::NormalUnsharp, p1);
        const std::vector<float> e3 = r.Render(lx, RelightMode::NormalUnsharp, p3);
        const size_t right = (size_t(16) * W + W / 2) * 3, far = (size_t(16) * W + W - 3) * 3;
        CHECK(e1[right] > base[right] * 1.01f);  // right of the step: tilted further towards the light
        CHECK(e3[right] > e1[right]);
        CHECK(e1[far] == Approx(base[far]).margin(1e-6));  // beyond the 5-pass box's reach
    }
}

TEST_CASE("enhance: multi-light detail takes the best light per tile", "[enhance]") {
    Region r(48, 32);
    const RexrHeader& h = r.h;
    RexrHeader cone = h;
    cone.sampled_cone_deg = 45;
    const std::vector<Vec3> c9 = MultiLightCandidates(cone, 9), c49 = MultiLightCandidates(cone, 49);
    REQUIRE(c9.size() == 9);
    REQUIRE(c49.size() == 49);
    CHECK(AngleDeg(c9[4], Vec3(0, 0, 1)) == Approx(0).margin(1e-9));  // the zenith at the centre
    for (const Vec3& v : c49)
        CHECK(ZenithDeg(v) <= 45.0 + 1e-9);
    // Flat and constant: no tile has any detail, the zenith is the brightest candidate everywhere.
    ModeParams p;
    p.samples = 9;
    const std::vector<float> e = r.Render(Vec3(0.5, 0, 0.8), RelightMode::MultiLight, p);
    for (size_t i = 0; i < r.b.Pixels(); ++i)
        REQUIRE(e[i * 3] == Approx(0.5).margin(1e-5));

    // Detail on the left: a sawtooth along x on the first 24 columns (3 px of slope 0.5, 1 px of
    // slope −1.5: the light from +x sees it best, and no other candidate as well), flat beyond.
    // Where there is detail the raking light wins the tiles; on the flat part the zenith still
    // wins; everywhere the result is a convex combination of the candidates' relit images.
    Region d(96, 32);
    for (int y = 0; y < 32; ++y)
        for (int x = 0; x < 24; ++x)
            d.Normal(size_t(y) * 96 + x, Vec3(x % 4 == 3 ? 1.5 : -0.5, 0.0, 1.0));
    const std::vector<float> m = d.Render(Vec3(0.5, 0, 0.8), RelightMode::MultiLight, p);
    const std::vector<Vec3> cands = MultiLightCandidates(d.h, 9);
    std::vector<std::vector<float>> relit;
    for (const Vec3& c : cands)
        relit.push_back(d.Render(c, RelightMode::Relit));
    auto contrast = [&](const std::vector<float>& img, int x0, int x1) {  // max − min of rows 8..23
        float lo = 1e9f, hi = -1e9f;
        for (int y = 8; y < 24; ++y)
            for (int x = x0; x < x1; ++x) {
                lo = std::min(lo, img[(size_t(y) * 96 + x) * 3]);
                hi = std::max(hi, img[(size_t(y) * 96 + x) * 3]);
            }
        return hi - lo;
    };
    float best = 0.0f;
    for (const auto& img : relit)
        best = std::max(best, contrast(img, 4, 12));
    INFO("ridges' contrast: multi-light " << contrast(m, 4, 12) << ", the best candidate " << best);
    CHECK(contrast(m, 4, 12) > 0.5f * best);
    for (int y = 8; y < 24; ++y)
        for (int x = 64; x < 90; ++x)  // two tiles and more from the ridges: the zenith, 0.5
            REQUIRE(m[(size_t(y) * 96 + x) * 3] == Approx(0.5).margin(1e-5));
    for (size_t i = 0; i < d.b.Pixels(); ++i) {
        float lo = 1e9f, hi = -1e9f;
        for (const auto& img : relit) {
            lo = std::min(lo, img[i * 3]);
            hi = std::max(hi, img[i * 3]);
        }
        REQUIRE(m[i * 3] >= lo - 1e-5f);
        REQUIRE(m[i * 3] <= hi + 1e-5f);
    }
}

TEST_CASE("enhance: parameters are named, ranged and printed as the viewer and the plugin carry them", "[enhance]") {
    ModeParams p;
    SetModeParam(p, RelightMode::Specular, "ks", "0.25", "--ks");
    CHECK(p.ks == 0.25);
    CHECK(ModeParamString(p, RelightMode::Specular) == "kd=0.4&ks=0.25&exp=75");
    CHECK(ModeParamString(p, RelightMode::Relit).empty());
    CHECK(ModeParamValue(p, RelightMode::DiffuseGain, "gain") == 2.0);
    CHECK(ModeParamValue(p, RelightMode::ImageUnsharp, "gain") == 1.0);
    CHECK_THROWS_WITH(SetModeParam(p, RelightMode::Specular, "ks", "1.5", "--ks"),
                      Catch::Matchers::Contains("ks=1.5 is outside 0-1 for mode specular"));
    CHECK_THROWS_WITH(SetModeParam(p, RelightMode::Specular, "gain", "2", "x.rexr"),
                      Catch::Matchers::Contains("mode specular has no parameter 'gain' (it has kd, ks, exp)"));
    CHECK_THROWS_WITH(SetModeParam(p, RelightMode::Relit, "ks", "0.5", "x"), Catch::Matchers::Contains("(it has none)"));
    CHECK_THROWS_WITH(SetModeParam(p, RelightMode::MultiLight, "samples", "10", "x"),
                      Catch::Matchers::Contains("must be 9, 25 or 49"));
    CHECK_THROWS_WITH(SetModeParam(p, RelightMode::DiffuseGain, "gain", "abc", "x"), Catch::Matchers::Contains("x: gain"));
    CHECK_THROWS_WITH(ParseRelightMode("sharp"), Catch::Matchers::Contains("multi-light"));
    for (RelightMode m : AllRelightModes())
        CHECK(ParseRelightMode(RelightModeName(m)) == m);
}

TEST_CASE("enhance: the viewer's 8-bit sRGB codes are exactly round(255 * LinearToSrgb(v))", "[enhance]") {
    RexrHeader h;
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-0.1f, 1.1f);
    std::vector<float> v(300000);
    for (float& x : v)
        x = u(rng);
    for (int k = 0; k <= 4096; ++k)  // dense near black, where codes change fastest
        v.push_back(float(k) / 4096.0f * 0.01f);
    while (v.size() % 3)
        v.push_back(0.5f);
    std::vector<uint8_t> rgba(v.size() / 3 * 4);
    EncodeForDisplay8(h, RelightMode::Relit, v.data(), v.size() / 3, rgba.data());
    size_t bad = 0;
    for (size_t i = 0; i < v.size(); ++i) {
        const uint8_t want = uint8_t(std::clamp(LinearToSrgb(v[i]), 0.0f, 1.0f) * 255.0f + 0.5f);
        bad += rgba[i / 3 * 4 + i % 3] != want;
    }
    CHECK(bad == 0);
}
