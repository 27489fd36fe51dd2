// SPDX-License-Identifier: MIT
// Simulator physics against closed forms: Lambert's law for the declared lights,
// distant-light truth, cast shadows, the specular lobe, black frames and noise.
#include <catch2/catch.hpp>

#include <cmath>

#include "screenlit/error.h"
#include "screenlit/simulator.h"
#include "test_util.h"

using namespace screenlit;

namespace {

CapturePlan SmallPlan(const char* name = "single_monitor.json") {
    CaptureConfig cfg = LoadCaptureConfig(test::SampleConfig(name));
    cfg.camera.width_px = 128;
    cfg.camera.height_px = 96;
    return MakePlan(cfg, "exr");
}

}  // namespace

TEST_CASE("Matte sphere obeys rho*(n.s) for the declared lights near the object centre", "[sim]") {
    // The declared lights are those of black-subtracted photos (the sample monitors have
    // a black level of 0.2 % of white, which over a whole screen is ~5 % of a patch).
    for (const char* name : {"single_monitor.json", "dual_monitor.json"}) {
        CapturePlan plan = SmallPlan(name);
        Simulator sim(plan, SceneKind::Sphere, Material{MaterialKind::Matte}, SimulateOptions{});
        const Scene& sc = sim.GetScene();
        double worst = 0;
        const Image black = sim.RenderBlack();
        for (size_t i = 0; i < plan.shots.size(); ++i) {
            Image img = sim.RenderShot(i);
            for (size_t k = 0; k < img.pixels.size(); ++k)
                img.pixels[k] -= black.pixels[k];
            const Vec3 s = plan.shots[i].direction * plan.shots[i].intensity;
            for (int y = 0; y < sc.Height(); ++y)
                for (int x = 0; x < sc.Width(); ++x) {
                    Vec3 p = sc.Position(x, y);
                    if (p.x * p.x + p.y * p.y > 2.0 * 2.0)  // within 2 mm of the centre
                        continue;
                    for (int c = 0; c < 3; ++c) {
                        double expect = sc.Albedo(x, y)[c] * Dot(sc.Normal(x, y), s);
                        worst = std::max(worst, std::fabs(img.at(x, y, c) / expect - 1.0));
                    }
                }
        }
        INFO(name);
        CHECK(worst < 0.02);
    }
}

TEST_CASE("Distant-light truth is rho*max(0, n.l) on an unshadowed matte sphere", "[sim]") {
    CapturePlan plan = SmallPlan();
    Simulator sim(plan, SceneKind::Sphere, Material{MaterialKind::Matte}, SimulateOptions{});
    const Scene& sc = sim.GetScene();
    const Vec3 l = Normalize(Vec3(0.3, -0.2, 0.9));
    Image img = sim.RenderDistant(l);
    int checked = 0;
    for (int y = 0; y < sc.Height(); ++y)
        for (int x = 0; x < sc.Width(); ++x) {
            Vec3 n = sc.Normal(x, y);
            if (n.z > 0.999)  // the table and the apex: no cast shadow from elsewhere here
                continue;
            double expect = sc.Albedo(x, y)[1] * std::max(0.0, Dot(n, l));
            CHECK(img.at(x, y, 1) == Approx(expect).margin(1e-6));
            ++checked;
        }
    CHECK(checked > 1000);
    // Sphere normals are radial: n = (x, y, z + R) / R.
    Vec3 p = sc.Position(80, 40), n = sc.Normal(80, 40);
    const double R = 0.4 * 60.0;
    CHECK(Length(n - Normalize(Vec3(p.x, p.y, p.z + R))) < 1e-6);
}

TEST_CASE("The sphere casts a shadow on the table; the relief shadows itself", "[sim]") {
    CapturePlan plan = SmallPlan();
    Simulator sphere(plan, SceneKind::Sphere, Material{MaterialKind::Matte}, SimulateOptions{});
    const Scene& sc = sphere.GetScene();
    // Light from +x at 60° zenith: table points just left (−x) of the sphere are dark.
    Vec3 l(std::sin(kPi / 3), 0, std::cos(kPi / 3));
    Image img = sphere.RenderDistant(l);
    // Pixel on the table 3 mm left of the rim (R = 24 mm) on the horizontal midline.
    int xl = int((40.0 - 27.0) / (80.0 / 128)), xr = int((40.0 + 27.0) / (80.0 / 128)), ym = 48;
    CHECK(sc.Normal(xl, ym).z == Approx(1.0));
    CHECK(img.at(xl, ym, 0) == 0.0f);
    CHECK(img.at(xr, ym, 0) == Approx(sc.Albedo(xr, ym)[0] * l.z).epsilon(1e-5));
    // The relief: a grazing light leaves shadowed points that face the light.
    Simulator relief(plan, SceneKind::Relief, Material{MaterialKind::Matte}, SimulateOptions{});
    const Scene& rs = relief.GetScene();
    Vec3 g = Normalize(Vec3(1, 0, 0.15));
    Image gi = relief.RenderDistant(g), zi = relief.RenderDistant(Vec3(0, 0, 1));
    int shadowed_facing = 0;
    for (int y = 0; y < rs.Height(); ++y)
        for (int x = 0; x < rs.Width(); ++x)
            if (Dot(rs.Normal(x, y), g) > 0.05 && gi.at(x, y, 0) == 0.0f) {
                ++shadowed_facing;
                CHECK(zi.at(x, y, 0) > 0.0f);  // lit from the zenith
            }
    CHECK(shadowed_facing > 50);
}

TEST_CASE("The stone: rough everywhere, cast shadows in its grooves under a raking light", "[sim]") {
    CapturePlan plan = SmallPlan();
    Simulator stone(plan, SceneKind::Stone, Material{MaterialKind::Matte}, SimulateOptions{});
    const Scene& sc = stone.GetScene();
    // Rough: the normals spread (mean tilt 10–25°); the slab fills the frame.
    double tilt = 0.0;
    int object = 0;
    for (int y = 0; y < sc.Height(); ++y)
        for (int x = 0; x < sc.Width(); ++x) {
            tilt += std::acos(std::min(1.0, sc.Normal(x, y).z)) * 180.0 / kPi;
            object += sc.OnObject(x, y);
        }
    tilt /= double(sc.Width() * sc.Height());
    CHECK(tilt > 10.0);  // 17.9 today
    CHECK(tilt < 25.0);
    CHECK(object == sc.Width() * sc.Height());
    // At 75° from the zenith 2–15 % of the points that face the light are in a cast
    // shadow (black: no ambient), all of them lit from the zenith.
    const Vec3 g = Normalize(Vec3(std::sin(75 * kPi / 180), 0, std::cos(75 * kPi / 180)));
    Image gi = stone.RenderDistant(g), zi = stone.RenderDistant(Vec3(0, 0, 1));
    int facing = 0, shadowed = 0;
    for (int y = 0; y < sc.Height(); ++y)
        for (int x = 0; x < sc.Width(); ++x)
            if (Dot(sc.Normal(x, y), g) > 0.05) {
                ++facing;
                if (gi.at(x, y, 0) == 0.0f) {
                    ++shadowed;
                    CHECK(zi.at(x, y, 0) > 0.0f);
                }
            }
    CHECK(shadowed > facing / 50);  // 6.7 % today
    CHECK(shadowed < facing * 15 / 100);
}

TEST_CASE("The step: a crack whose lifted side stands 2.5 mm proud at its middle, and the height map is the truth", "[sim]") {
    CapturePlan plan = SmallPlan();  // 128 x 96 px over 80 mm
    Simulator step(plan, SceneKind::Step, Material{MaterialKind::Matte}, SimulateOptions{});
    const Scene& sc = step.GetScene();
    const Image h = step.HeightMap();
    REQUIRE(h.channels == 1);
    const int xc = sc.Width() / 2, ym = sc.Height() / 2;  // the crack is x = 0 mm, the middle y = 0
    // Across the crack at its middle the height jumps by D·cos²(0) = 2.5 mm (the two bumps, over
    // 3σ away, change the one-pixel difference by under 1e-3 mm); the normals either side have no x part.
    CHECK(h.at(xc, ym, 0) - h.at(xc - 1, ym, 0) == Approx(2.5).margin(2e-3));
    CHECK(sc.Normal(xc, ym).x == Approx(0.0).margin(1e-3));
    CHECK(sc.Normal(xc - 1, ym).x == Approx(0.0).margin(1e-3));
    // Beyond the crack's ends (|y| > 21 mm) the surface is whole: no jump.
    CHECK(std::fabs(h.at(xc, 2, 0) - h.at(xc - 1, 2, 0)) < 1e-3);
    for (int y = 0; y < sc.Height(); y += 7)
        for (int x = 0; x < sc.Width(); x += 5)
            CHECK(h.at(x, y, 0) == sc.HeightMm(x, y));
}

TEST_CASE("Glossy: the highlight sits where the normal is the half vector", "[sim]") {
    CapturePlan plan = SmallPlan();
    Material m{MaterialKind::Glossy, 0.5, 80.0};
    Simulator sim(plan, SceneKind::Sphere, m, SimulateOptions{});
    const Scene& sc = sim.GetScene();
    const Vec3 l = Normalize(Vec3(-0.4, 0.3, 0.85));
    const Vec3 h = Normalize(l + Vec3(0, 0, 1));
    Image img = sim.RenderDistant(l);
    double best = -1;
    Vec3 best_n;
    for (int y = 0; y < sc.Height(); ++y)
        for (int x = 0; x < sc.Width(); ++x) {
            double v = img.at(x, y, 0) - sc.Albedo(x, y)[0] * std::max(0.0, Dot(sc.Normal(x, y), l));
            if (v > best) {
                best = v;
                best_n = sc.Normal(x, y);
            }
        }
    CHECK(AngleDeg(best_n, h) < 2.5);  // pixel pitch on the sphere ≈ 1.5°
    // Peak of π·f_s·(n·l) at n = h: π·ks·(e+8)/(8π)·(h·l).
    CHECK(best == Approx(0.5 * 88.0 / 8.0 * Dot(h, l)).epsilon(0.03));
}

TEST_CASE("Glossy with zero specular renders exactly as matte", "[sim]") {
    // Matte unshadowed pixels take the exact polygon formula, glossy ones the 8×8
    // Gauss–Legendre area integral: they must agree.
    CapturePlan plan = SmallPlan();
    Simulator matte(plan, SceneKind::Relief, Material{MaterialKind::Matte}, SimulateOptions{});
    Simulator glossy(plan, SceneKind::Relief, Material{MaterialKind::Glossy, 0.0, 50.0}, SimulateOptions{});
    Image a = matte.RenderShot(7), b = glossy.RenderShot(7);
    double worst = 0;
    for (size_t k = 0; k < a.pixels.size(); ++k)
        worst = std::max(worst, std::fabs(double(a.pixels[k]) - b.pixels[k]) / (std::fabs(a.pixels[k]) + 1e-3));
    CHECK(worst < 1e-3);
}

TEST_CASE("Black frame holds monitor black and ambient; shot minus black is the patch light", "[sim]") {
    CapturePlan plan = SmallPlan();
    REQUIRE(plan.config.monitors[0].black_level > 0.0);
    SimulateOptions opt;
    opt.ambient = 0.05;
    Simulator sim(plan, SceneKind::Sphere, Material{MaterialKind::Matte}, opt);
    Simulator clean(plan, SceneKind::Sphere, Material{MaterialKind::Matte}, SimulateOptions{});
    Image black = sim.RenderBlack();
    Image shot = sim.RenderShot(3);
    Image ref = clean.RenderShot(3), refblack = clean.RenderBlack();
    const Scene& sc = sim.GetScene();
    // Black: ambient·ρ plus the black level of the whole screen (> 0).
    CHECK(black.at(64, 48, 0) > 0.05 * sc.Albedo(64, 48)[0]);
    double worst = 0;
    for (size_t k = 0; k < shot.pixels.size(); ++k) {
        double patch = double(shot.pixels[k]) - black.pixels[k];
        double expect = double(ref.pixels[k]) - refblack.pixels[k];
        worst = std::max(worst, std::fabs(patch - expect));
    }
    CHECK(worst < 1e-6);
}

TEST_CASE("Noise has the requested sigma; quantisation gives 8-bit levels", "[sim]") {
    CapturePlan plan = SmallPlan();
    SimulateOptions noisy;
    noisy.noise_sigma = 0.01;
    noisy.seed = 42;
    Simulator a(plan, SceneKind::Relief, Material{MaterialKind::Matte}, SimulateOptions{});
    Simulator b(plan, SceneKind::Relief, Material{MaterialKind::Matte}, noisy);
    Image clean = a.RenderShot(0), n = b.RenderShot(0), n2 = b.RenderShot(0);
    double sum = 0, sum2 = 0;
    for (size_t k = 0; k < clean.pixels.size(); ++k) {
        double d = double(n.pixels[k]) - clean.pixels[k];
        sum += d;
        sum2 += d * d;
    }
    const double N = double(clean.pixels.size());
    CHECK(std::sqrt(sum2 / N - (sum / N) * (sum / N)) == Approx(0.01).epsilon(0.03));
    CHECK(std::fabs(sum / N) < 3 * 0.01 / std::sqrt(N) + 1e-6);
    CHECK(n.pixels == n2.pixels);  // deterministic for a seed
    SimulateOptions q;
    q.quantize8 = true;
    Simulator c(plan, SceneKind::Relief, Material{MaterialKind::Matte}, q);
    Image qi = c.RenderShot(0);
    for (size_t k = 0; k < qi.pixels.size(); k += 97) {
        double level = qi.pixels[k] * 255.0;
        CHECK(std::fabs(level - std::round(level)) < 1e-4);
        CHECK(std::fabs(qi.pixels[k] - std::min(1.0f, clean.pixels[k])) <= 0.5 / 255 + 1e-6);
    }
}

TEST_CASE("A monitor's white_rgb tints each channel; the gray card is a flat neutral patch", "[sim]") {
    CapturePlan plan = SmallPlan("single_monitor_graycard.json");
    const double* rgb = plan.config.monitors[0].white_rgb;
    // Scale the card's ROI (given for 256x192) to the 128x96 test camera.
    for (int& v : plan.config.gray_card.roi)
        v /= 2;
    Simulator tinted(plan, SceneKind::Relief, Material{MaterialKind::Glossy}, SimulateOptions{});
    CapturePlan neutral_plan = plan;
    for (double& c : neutral_plan.config.monitors[0].white_rgb)
        c = 1.0;
    Simulator neutral(neutral_plan, SceneKind::Relief, Material{MaterialKind::Glossy}, SimulateOptions{});
    // Every emitter (patch and black level) is tinted, specular too: channel c scales by rgb[c].
    const Image a = tinted.RenderShot(8), b = neutral.RenderShot(8);
    double worst = 0;
    for (size_t k = 0; k < a.pixels.size(); ++k)
        worst = std::max(worst, std::fabs(a.pixels[k] - b.pixels[k] * rgb[k % 3]));
    CHECK(worst < 1e-6);
    // The card: reflectance 0.18 in every channel, on the flat table.
    const int* roi = plan.config.gray_card.roi;
    const Scene& sc = tinted.GetScene();
    for (int y = roi[1]; y < roi[1] + roi[3]; ++y)
        for (int x = roi[0]; x < roi[0] + roi[2]; ++x) {
            CHECK(sc.Albedo(x, y)[0] == Approx(0.18f));
            CHECK(sc.Albedo(x, y)[2] == Approx(0.18f));
            CHECK(sc.Normal(x, y).z == Approx(1.0));
        }
    // A card over the object is refused.
    CapturePlan bad = plan;
    bad.config.gray_card.roi[0] = 50;
    bad.config.gray_card.roi[1] = 40;
    CHECK_THROWS_WITH(Simulator(bad, SceneKind::Sphere, Material{}, SimulateOptions{}),
                      Catch::Contains("gray_card.roi_px: the card would cover the object"));
}

TEST_CASE("Unknown scene or material names are errors", "[sim][errors]") {
    CHECK_THROWS_WITH(ParseSceneKind("teapot"), "unknown scene 'teapot' (known: sphere, relief, stone, step, ball, fossil, coin)");
    CHECK_THROWS_WITH(ParseMaterialKind("metal"), "unknown material 'metal' (known: matte, glossy)");
}
