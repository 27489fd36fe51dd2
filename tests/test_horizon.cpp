// SPDX-License-Identifier: MIT
// Cast shadows: the horizon map against closed forms and a brute-force search over the same
// digital lines, the visibility ramp, the .rexr's horizon part, and shadows from a fit against
// the simulator's truth beyond the sampled cone.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>
#include <random>

#include "screenlit/capture_config.h"
#include "screenlit/fit.h"
#include "screenlit/horizon.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/capture_plan.h"
#include "screenlit/render.h"
#include "screenlit/rexr.h"
#include "screenlit/simulator.h"
#include "test_util.h"

using namespace screenlit;

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

double Elev(double rise, double dist) { return std::atan(rise / dist) / kDeg; }
double Code(const std::vector<uint8_t>& hz, int W, int H, int a, int x, int y) {
    return hz[size_t(a) * W * H + size_t(y) * W + x] * kHorizonStepDeg;
}

}  // namespace

TEST_CASE("horizon: a wall's elevation is atan((h - tolerance) / distance), by the digital line", "[horizon]") {
    const int W = 64, H = 48, A = 8;
    std::vector<float> z(size_t(W) * H, 0.0f);
    for (int y = 0; y < H; ++y)
        for (int x = 40; x < 44; ++x)
            z[size_t(y) * W + x] = 10.0f;
    std::vector<uint8_t> hz(size_t(A) * W * H);
    HorizonMap(z.data(), W, H, A, 0.5, hz.data());
    // From (20, 24): towards +x the wall's near face is 20 px away; 45° (up-right) it is met at
    // column 40, row 4: 20·√2 away; towards −x and straight up there is nothing.
    CHECK(Code(hz, W, H, 0, 20, 24) == Approx(Elev(9.5, 20)).margin(kHorizonStepDeg / 2));
    CHECK(Code(hz, W, H, 1, 20, 24) == Approx(Elev(9.5, 20 * std::sqrt(2.0))).margin(kHorizonStepDeg / 2));
    CHECK(Code(hz, W, H, 4, 20, 24) == 0.0);
    CHECK(Code(hz, W, H, 2, 20, 24) == 0.0);
    // On the wall's top, looking along it: flat, and the tolerance keeps it unshadowed.
    CHECK(Code(hz, W, H, 2, 41, 24) == 0.0);
    // Behind the wall (x = 50) looking back at it (−x): 6 px to its far face.
    CHECK(Code(hz, W, H, 4, 50, 24) == Approx(Elev(9.5, 7)).margin(kHorizonStepDeg / 2));
}

TEST_CASE("horizon: the convex-hull sweep equals a brute-force search over the same lines", "[horizon]") {
    const int W = 37, H = 29, A = 16;
    std::vector<float> z(size_t(W) * H);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            z[size_t(y) * W + x] = float(3.0 * std::sin(0.3 * x) * std::cos(0.21 * y) + 0.8 * u(rng));
    std::vector<uint8_t> hz(size_t(A) * W * H);
    HorizonMap(z.data(), W, H, A, 0.5, hz.data());
    // The same digital lines: step one cell on the major axis, round(m·k) on the minor one.
    int worst = 0;
    for (int a = 0; a < A; ++a) {
        const double phi = 2.0 * 3.14159265358979323846 * a / A;
        double dx = std::cos(phi), dy = -std::sin(phi);
        if (std::fabs(dx) < 1e-12) dx = 0;
        if (std::fabs(dy) < 1e-12) dy = 0;
        const bool col = std::fabs(dx) >= std::fabs(dy);
        const double major = col ? dx : dy, minor = col ? dy : dx;
        const int sg = major > 0 ? 1 : -1;
        const double m = minor / std::fabs(major), len = 1.0 / std::fabs(major);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const int i0 = col ? x : y, j0 = col ? y : x;
                const long c = j0 - std::lround(m * double(i0 * sg));
                double best = 0.0;
                for (int i = 0; i < (col ? W : H); ++i) {
                    if ((i - i0) * sg <= 0)
                        continue;  // not ahead
                    const long j = c + std::lround(m * double(i * sg));
                    if (j < 0 || j >= (col ? H : W))
                        continue;
                    const float zq = col ? z[size_t(j) * W + i] : z[size_t(i) * W + j];
                    best = std::max(best, (zq - z[size_t(y) * W + x] - 0.5) / (double((i - i0) * sg) * len));
                }
                const long want = std::min(std::lround(std::atan(best) / kDeg / kHorizonStepDeg), 179L);
                worst = std::max(worst, int(std::labs(want - long(hz[size_t(a) * W * H + size_t(y) * W + x]))));
            }
    }
    CHECK(worst == 0);
}

TEST_CASE("horizon: the visibility ramps over the softness, interpolated between azimuths", "[horizon]") {
    const int A = 16;
    std::vector<float> hz(A, 0.0f);  // one pixel, stride 1
    hz[0] = 30.0f;
    hz[1] = 10.0f;
    auto light = [](double az_deg, double el_deg) {
        return Vec3(std::cos(el_deg * kDeg) * std::cos(az_deg * kDeg), std::cos(el_deg * kDeg) * std::sin(az_deg * kDeg),
                    std::sin(el_deg * kDeg));
    };
    CHECK(ShadowVisibility(LookupShadow(light(0, 30), A, 4.0), hz.data(), 1) == Approx(0.5).margin(1e-4));
    CHECK(ShadowVisibility(LookupShadow(light(0, 32), A, 4.0), hz.data(), 1) == Approx(1.0));
    CHECK(ShadowVisibility(LookupShadow(light(0, 28), A, 4.0), hz.data(), 1) == Approx(0.0));
    CHECK(ShadowVisibility(LookupShadow(light(0, 29), A, 4.0), hz.data(), 1) == Approx(0.25).margin(1e-4));
    // Halfway between azimuths 0 and 1 (11.25°): horizon 20°.
    CHECK(ShadowVisibility(LookupShadow(light(11.25, 20), A, 4.0), hz.data(), 1) == Approx(0.5).margin(1e-3));
    CHECK(ShadowVisibility(LookupShadow(Vec3(0, 0, 1), A, 4.0), hz.data(), 1) == 1.0f);
    CHECK(ShadowVisibility(LookupShadow(light(180, 5), A, 4.0), hz.data(), 1) == 1.0f);  // flat that way
}

TEST_CASE("horizon: a fit's cast shadows beyond the cone against the simulator's truth", "[horizon][fit]") {
    test::ScratchDir dir;
    CaptureConfig cfg = LoadCaptureConfig(test::SampleConfig("single_monitor.json"));
    cfg.camera.width_px = 128;
    cfg.camera.height_px = 96;
    const CapturePlan plan = MakePlan(cfg, "exr");
    Simulator sim(plan, SceneKind::Stone, Material{MaterialKind::Matte}, SimulateOptions());
    // A dome's rings within 45° (1 + 6 + 6 + 6 lights), as bench/extrapolation.sh.
    auto dir_of = [](double zen, double az) {
        return Vec3(std::sin(zen * kDeg) * std::cos(az * kDeg), std::sin(zen * kDeg) * std::sin(az * kDeg),
                    std::cos(zen * kDeg));
    };
    std::ofstream lp(dir / "lights.lp");
    lp << 19 << "\n";
    int n = 0;
    const int zen[4] = {6, 18, 30, 42}, cnt[4] = {1, 6, 6, 6};
    for (int r = 0; r < 4; ++r)
        for (int i = 0; i < cnt[r]; ++i) {
            const Vec3 l = dir_of(zen[r], 360.0 / cnt[r] * i + 17 * (r + 1));
            const std::string f = "l" + std::to_string(n++) + ".exr";
            WriteImage(dir / f, sim.RenderDistant(l), PixelType::Float);
            lp << f << " " << l.x << " " << l.y << " " << l.z << "\n";
        }
    lp.close();
    const LightSet set = ReadLightSet(dir / "lights.lp");
    FitOptions fo;
    fo.order = 2;
    FitCapture(set, fo, dir / "shadows.rexr");
    fo.shadows = false;
    FitCapture(set, fo, dir / "plain.rexr");
    RexrReader with(dir / "shadows.rexr"), without(dir / "plain.rexr");
    REQUIRE(with.Header().horizon_azimuths == kHorizonAzimuths);
    REQUIRE(without.Header().horizon_azimuths == 0);
    auto rmse = [](const Image& a, const Image& b) {
        double s = 0;
        for (size_t i = 0; i < a.pixels.size(); ++i)
            s += std::pow(255.0 * (a.pixels[i] - b.pixels[i]), 2);
        return std::sqrt(s / double(a.pixels.size()));
    };
    // Inside the sampled region nothing changes (α = 0: the HSH alone).
    const Vec3 in = dir_of(20, 100);
    CHECK(rmse(RelightFile(with, in, RelightMode::Relit), RelightFile(without, in, RelightMode::Relit)) == 0.0);
    // Low lights: the grooves and ridges shadow the stone; Lambert without shadows lights them.
    double e_with = 0, e_without = 0;
    for (double az = 0; az < 360; az += 45) {
        const Vec3 l = dir_of(76, az);
        const Image truth = sim.RenderDistant(l);
        e_with += std::pow(rmse(RelightFile(with, l, RelightMode::Relit), truth), 2);
        e_without += std::pow(rmse(RelightFile(without, l, RelightMode::Relit), truth), 2);
    }
    e_with = std::sqrt(e_with / 8);
    e_without = std::sqrt(e_without / 8);
    INFO("relit RMSE at 76 deg: " << e_with << " with shadows, " << e_without << " without");
    // Measured 7.60 against 10.28 here (0.74; bench/extrapolation.sh's 256x192 stone with noise:
    // 6.6 against 11.9 at 75-90°): the shadows must take at least a fifth of the error away.
    CHECK(e_with < 0.8 * e_without);
}

namespace {

// A .rexr of a smooth bump (z = A·exp(−r²/2s²), in pixels) on a flat table, order 1, full layout:
// its normals are the bump's exactly, its horizon part the HorizonMap of the bump's height on the
// horizon grid (the height in grid pixels at the grid pixels' centres), handed to the writer.
void WriteBump(const std::string& path, int W, int H, double A, double s, int azimuths) {
    RexrHeader h;
    h.width = W;
    h.height = H;
    h.order = 1;
    h.light_directions = {Vec3(0, 0, 1), Normalize(Vec3(0.3, 0.1, 0.9)), Normalize(Vec3(-0.3, 0.2, 0.9)),
                          Normalize(Vec3(0.1, -0.3, 0.9))};
    h.sampled_cone_deg = 20;
    h.horizon_azimuths = azimuths;
    RexrWriter w(path, h, true);
    {
        const int L = RexrHorizonLevel(W, H), B = 1 << L, gw = (W + B - 1) / B, gh = (H + B - 1) / B;
        std::vector<float> z(size_t(gw) * gh);
        for (int gy = 0; gy < gh; ++gy)
            for (int gx = 0; gx < gw; ++gx) {
                const double dx = B * (gx + 0.5) - 0.5 - 0.5 * W, dy = B * (gy + 0.5) - 0.5 - 0.5 * H;
                z[size_t(gy) * gw + gx] = float(A * std::exp(-(dx * dx + dy * dy) / (2 * s * s)) / B);
            }
        std::vector<uint8_t> codes(z.size() * size_t(azimuths));
        HorizonMap(z.data(), gw, gh, azimuths, kHorizonTolerancePx, codes.data());
        w.SetCastShadows(std::move(codes), "stored: a test's bump");
    }
    RexrBand b;
    const int rows = 64;
    for (int y0 = 0; y0 < H; y0 += rows) {
        const int n = std::min(rows, H - y0);
        b.Resize(y0, n, W, h.Terms());
        std::fill(b.coeff.begin(), b.coeff.end(), 0.1f);
        std::fill(b.albedo.begin(), b.albedo.end(), 0.5f);
        std::fill(b.preview.begin(), b.preview.end(), 0.5f);
        const size_t px = b.Pixels();
        for (int r = 0; r < n; ++r)
            for (int x = 0; x < W; ++x) {
                const double dx = x - 0.5 * W, dy = (y0 + r) - 0.5 * H, e = A * std::exp(-(dx * dx + dy * dy) / (2 * s * s));
                // z(x, row): ∂z/∂x = −dx/s²·z, ∂z/∂row = −dy/s²·z; n ∝ (−∂z/∂x, +∂z/∂row, 1).
                const Vec3 nv = Normalize(Vec3(dx / (s * s) * e, -dy / (s * s) * e, 1.0));
                const size_t p = size_t(r) * W + x;
                b.normal[p] = float(nv.x);
                b.normal[px + p] = float(nv.y);
                b.normal[2 * px + p] = float(nv.z);
            }
        w.WriteBand(b);
    }
    w.Finish();
}

// The elevation of the bump's highest point seen from (x, row) towards +x, from its formula.
double BumpHorizon(int W, int H, double A, double s, int x, int row, double tolerance) {
    auto z = [&](double px) {
        const double dx = px - 0.5 * W, dy = row - 0.5 * H;
        return A * std::exp(-(dx * dx + dy * dy) / (2 * s * s));
    };
    double best = 0.0;
    for (int q = x + 1; q < W; ++q)
        best = std::max(best, (z(q) - z(x) - tolerance) / (q - x));
    return std::atan(best) / kDeg;
}

}  // namespace

TEST_CASE("horizon: a fit-sized file stores its horizon as a grid, read back at every pixel", "[horizon][rexr]") {
    test::ScratchDir dir;
    // Small: the horizon at full resolution. The bump's shadow side, 60 px left of its top.
    const int W = 320, H = 200;
    WriteBump(dir / "small.rexr", W, H, 30.0, 25.0, 16);
    RexrReader small(dir / "small.rexr");
    REQUIRE(small.Header().horizon_level == 0);
    RexrBand b;
    small.ReadBand(0, H, b, kPartHorizon);
    REQUIRE(b.azimuths == 16);
    // Within a degree of the formula's horizon (the stored elevations are multiples of 0.5°, the
    // digital line's points are whole pixels).
    for (int x : {W / 2 - 60, W / 2 - 40, W / 2 - 100})
        CHECK(b.horizon[size_t(H / 2) * W + x] == Approx(BumpHorizon(W, H, 30.0, 25.0, x, H / 2, 0.5)).margin(1.0));
    CHECK(b.horizon[size_t(H / 2) * W + W / 2 + 60] == Approx(0.0).margin(0.5));  // nothing rises beyond, towards +x

    // More than kRexrHorizonPixels: a grid of half the size a side, upsampled on read. The same
    // bump at twice the scale has the same angles (the tolerance is half a grid pixel: one pixel here).
    const int W2 = 4200, H2 = 1000;
    REQUIRE(int64_t(W2) * H2 > kRexrHorizonPixels);
    WriteBump(dir / "large.rexr", W2, H2, 240.0, 200.0, 8);
    RexrReader large(dir / "large.rexr");
    REQUIRE(large.Header().horizon_level == 1);
    REQUIRE(large.Header().horizon_azimuths == 8);
    RexrBand lb;
    const int y = H2 / 2 - 3;
    large.ReadBand(y, 5, lb, kPartHorizon);
    REQUIRE(lb.horizon.size() == size_t(8) * 5 * W2);
    for (int x : {W2 / 2 - 480, W2 / 2 - 320, W2 / 2 - 800})
        CHECK(lb.horizon[size_t(3) * W2 + x] == Approx(BumpHorizon(W2, H2, 240.0, 200.0, x, y + 3, 1.0)).margin(1.0));
    // Bilinear between grid pixels: neighbouring pixels never jump by more than the grid's own step.
    double jump = 0;
    for (int x = 1; x < W2; ++x)
        jump = std::max(jump, double(std::fabs(lb.horizon[size_t(3) * W2 + x] - lb.horizon[size_t(3) * W2 + x - 1])));
    CHECK(jump < 2.0);
    // A band read in pieces gives the same values as in one (the grid rows around each piece).
    RexrBand one, two;
    large.ReadBand(100, 37, one, kPartHorizon);
    large.ReadBand(100, 20, two, kPartHorizon);
    for (int a = 0; a < 8; ++a)
        for (size_t p = 0; p < size_t(20) * W2; ++p)
            REQUIRE(two.horizon[size_t(a) * 20 * W2 + p] == one.horizon[size_t(a) * 37 * W2 + p]);
}

TEST_CASE("horizon: out-of-range horizon attributes are one-line errors naming the file", "[horizon][rexr][errors]") {
    test::ScratchDir dir;
    WriteBump(dir / "many.rexr", 40, 30, 5.0, 6.0, 65);  // 65 azimuths: more than a reader takes
    CHECK_THROWS_WITH(RexrReader(dir / "many.rexr"), Catch::Contains("many.rexr") &&
                                                          Catch::Contains("screenlit:horizonAzimuths"));
    WriteBump(dir / "few.rexr", 40, 30, 5.0, 6.0, 3);
    CHECK_THROWS_WITH(RexrReader(dir / "few.rexr"), Catch::Contains("screenlit:horizonAzimuths"));
    WriteBump(dir / "ok.rexr", 40, 30, 5.0, 6.0, 4);
    CHECK(RexrReader(dir / "ok.rexr").Header().horizon_azimuths == 4);
}
