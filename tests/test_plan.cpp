// SPDX-License-Identifier: MIT
// Plans: the declared light of every shot is the exact vector irradiance of its patch.
#include <catch2/catch.hpp>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

#include "screenlit/image_io.h"
#include "screenlit/light_field.h"
#include "screenlit/light_set.h"
#include "screenlit/capture_plan.h"
#include "test_util.h"

using namespace screenlit;

namespace {

// Brute-force S of a monitor patch by a 300×300 midpoint rule over its pixels' area.
Vec3 BruteLight(const Monitor& m, const PixelRect& r) {
    const int n = 300;
    Vec3 s;
    const Quad q = m.RectCorners(r);
    const double dA = QuadArea(q) / (double(n) * n);
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            Vec3 p = m.PixelToMm(r.x + (i + 0.5) * r.w / n, r.y + (j + 0.5) * r.h / n);
            double d2 = Dot(p, p);
            Vec3 om = p / std::sqrt(d2);
            s += om * (-Dot(m.normal, om) * dA / d2);
        }
    return s * ((m.PatchRadiance() - m.black_level) / kPi);
}

}  // namespace

TEST_CASE("Planned lights agree with brute-force quadrature within 0.5 deg and 3 %", "[plan]") {
    for (const char* name : {"single_monitor.json", "dual_monitor.json"}) {
        CapturePlan plan = MakePlan(LoadCaptureConfig(test::SampleConfig(name)));
        double maxv = 0;
        std::vector<Vec3> brute;
        for (const Shot& s : plan.shots) {
            brute.push_back(BruteLight(plan.config.monitors[s.patch.monitor], s.patch.rect));
            maxv = std::max(maxv, Length(brute.back()));
        }
        for (size_t i = 0; i < plan.shots.size(); ++i) {
            const Shot& s = plan.shots[i];
            CHECK(AngleDeg(s.direction, brute[i]) < 0.5);
            CHECK(s.intensity == Approx(Length(brute[i]) / maxv).epsilon(0.03));
            // And much tighter than the requirement: the formula is exact.
            CHECK(AngleDeg(s.direction, brute[i]) < 0.01);
        }
        CHECK(plan.irradiance_unit == Approx(maxv).epsilon(1e-4));
    }
}

TEST_CASE("Single monitor lights stay within its cone; dual monitors reach both sides", "[plan]") {
    CapturePlan one = MakePlan(LoadCaptureConfig(test::SampleConfig("single_monitor.json")));
    double zmax = 0;
    for (const Shot& s : one.shots)
        zmax = std::max(zmax, ZenithDeg(s.direction));
    CHECK(zmax < 45.0);
    CHECK(zmax > 25.0);
    CapturePlan two = MakePlan(LoadCaptureConfig(test::SampleConfig("dual_monitor.json")));
    int left = 0, right = 0;
    zmax = 0;
    for (const Shot& s : two.shots) {
        left += s.direction.x < 0;
        right += s.direction.x > 0;
        zmax = std::max(zmax, ZenithDeg(s.direction));
    }
    CHECK(left == 16);
    CHECK(right == 16);
    CHECK(zmax > 60.0);
    // Monitor 0 sits at −x: its patches light from the left.
    for (const Shot& s : two.shots)
        CHECK((s.patch.monitor == 0) == (s.direction.x < 0));
}

TEST_CASE("Clark option differs from exact by the expected small amount", "[plan]") {
    CaptureConfig cfg = LoadCaptureConfig(test::SampleConfig("single_monitor.json"));
    CapturePlan exact = MakePlan(cfg);
    cfg.light_model = LightModel::Clark;
    CapturePlan clark = MakePlan(cfg);
    double worst = 0;
    for (size_t i = 0; i < exact.shots.size(); ++i)
        worst = std::max(worst, AngleDeg(exact.shots[i].direction, clark.shots[i].direction));
    // 224×210 px patches (≈ 63×59 mm) at ≈ 300–350 mm: (a/d)² ≈ 4 %, a fraction of a degree.
    CHECK(worst > 0.01);
    CHECK(worst < 1.0);
}

TEST_CASE("Plan files: patterns, capture.json and lights.lp round trip", "[plan]") {
    test::ScratchDir tmp;
    CapturePlan plan = MakePlan(LoadCaptureConfig(test::SampleConfig("dual_monitor.json")));
    WritePlanFiles(plan, tmp.Path(), true);
    // Patterns: one per monitor per shot, white exactly on the patch.
    const Shot& s = plan.shots[5];
    REQUIRE(s.patterns.size() == 2);
    Image lit = ReadImage(tmp / s.patterns[s.patch.monitor]);
    Image dark = ReadImage(tmp / s.patterns[1 - s.patch.monitor]);
    CHECK(lit.width == 1680);
    CHECK(lit.height == 1050);
    double lit_sum = 0, dark_sum = 0;
    for (float v : lit.pixels) lit_sum += v;
    for (float v : dark.pixels) dark_sum += v;
    CHECK(lit_sum == Approx(3.0 * s.patch.rect.w * s.patch.rect.h));
    CHECK(dark_sum == 0.0);
    CHECK(lit.at(s.patch.rect.x, s.patch.rect.y, 0) == 1.0f);
    CHECK(lit.at(s.patch.rect.x - 1, s.patch.rect.y, 0) == 0.0f);
    CHECK(std::filesystem::exists(tmp / "patterns/black_m0.png"));

    LightSet fromjson = ReadCaptureJson(tmp / "capture.json");
    LightSet fromlp = ReadLp(tmp / "lights.lp");
    REQUIRE(fromjson.lights.size() == plan.shots.size());
    REQUIRE(fromlp.lights.size() == plan.shots.size());
    CHECK(fromjson.black_frame == "images/black.jpg");
    for (size_t i = 0; i < plan.shots.size(); ++i) {
        CHECK(fromjson.lights[i].file == plan.shots[i].file);
        CHECK(Length(fromjson.lights[i].direction - plan.shots[i].direction) < 1e-12);
        CHECK(fromjson.lights[i].intensity == Approx(plan.shots[i].intensity).epsilon(1e-12));
        CHECK(Length(fromlp.lights[i].direction - plan.shots[i].direction) < 1e-8);
    }
    // The manifest carries the corners and the configuration it came from.
    std::ifstream in(tmp / "capture.json");
    nlohmann::json j = nlohmann::json::parse(in);
    CHECK(j["shots"][5]["patch"]["corners_mm"].size() == 4);
    CHECK(j["config"]["monitors"].size() == 2);
    CHECK(j["irradiance_unit"].get<double>() == Approx(plan.irradiance_unit));
}

TEST_CASE("Light field: far field is the declared lights; near field the exact patch light", "[plan][field]") {
    test::ScratchDir tmp;
    CapturePlan plan = MakePlan(LoadCaptureConfig(test::SampleConfig("single_monitor.json")));
    WritePlanFiles(plan, tmp.Path(), false);
    LightSet near = ReadCaptureJson(tmp / "capture.json");
    REQUIRE(near.geometry);
    LightSet far = ReadLp(tmp / "lights.lp");
    CHECK(!far.geometry);
    LightField ff(far, 400, 300), nf(near, 400, 300, 5, 5);
    CHECK(!ff.NearField());
    CHECK(nf.NearField());
    std::vector<Vec3> v;
    ff.VectorsAt(17, 230, v);
    for (size_t i = 0; i < v.size(); ++i)
        CHECK(Length(v[i] - far.lights[i].direction) < 1e-12);
    // Node (4, 0) is the top-right corner of the 80 × 60 mm field: (40, 30, 0) mm.
    const Vec3 p(40, 30, 0);
    for (size_t i = 0; i < plan.shots.size(); ++i) {
        const Shot& s = plan.shots[i];
        Vec3 exact = PatchLightVector(plan.config.monitors[0], s.corners_mm, p, LightModel::Exact) / plan.irradiance_unit;
        Vec3 got = nf.Node(4, 0)[i] * s.intensity;  // node vectors are relative to the declared intensity
        CHECK(AngleDeg(got, exact) < 1e-6);
        CHECK(Length(got) == Approx(Length(exact)).epsilon(1e-9));
    }
    // Between nodes: bilinear, and the centre pixel sees the declared light.
    nf.VectorsAt(200, 150, v);
    for (size_t i = 0; i < v.size(); ++i)
        CHECK(Length(v[i] - near.lights[i].direction) < 1e-9);
}
