// SPDX-License-Identifier: MIT
// Light directions from spheres in the photos, against the highlight-RTI simulator's truth.
// Targets (issue "Lights from the photos"): one sphere of radius >= 40 px, lights 10-80°
// zenith, noise and clipped highlights: median error <= 0.5°, worst <= 1.5°; two spheres
// and a pinhole camera: light positions within 3 % of their distance.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/simulator.h"
#include "screenlit/sphere_lights.h"
#include "test_util.h"

using namespace screenlit;
using Catch::Matchers::Contains;

namespace {

// The photos as 8-bit sRGB PNGs, or JPEGs of that quality.
std::vector<std::string> RenderAll(const DomeScene& s, const test::ScratchDir& dir, const std::string& prefix = "img",
                                   int jpeg_quality = 0) {
    std::vector<std::string> files;
    for (size_t i = 0; i < s.lights.size(); ++i) {
        char name[64];
        std::snprintf(name, sizeof name, "%s_%03zu.%s", prefix.c_str(), i, jpeg_quality ? "jpg" : "png");
        files.push_back(dir / name);
        WriteImageSrgb8(files.back(), RenderDome(s, s.lights[i], i + 1), jpeg_quality ? jpeg_quality : 92);
    }
    return files;
}

std::vector<DomeLight> Spiral(int n, double zmin, double zmax, double dist) {
    std::vector<DomeLight> out;
    for (int i = 0; i < n; ++i) {
        const double th = (zmin + (zmax - zmin) * (i + 0.5) / n) * kPi / 180, ph = i * 2.399963229728653;
        const Vec3 d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
        out.push_back({dist > 0 ? d * dist : d, dist > 0, 1.0});
    }
    return out;
}

// Every photo has its light.
void RequireAllLit(const SphereLightsResult& r, const std::vector<std::string>& files) {
    for (size_t i = 0; i < files.size(); ++i) {
        INFO(files[i] << ": " << r.problems[i]);
        REQUIRE(r.problems[i].empty());
    }
}

struct Errors {
    double median = 0, worst = 0;
};

Errors DirectionErrors(const SphereLightsResult& r, const DomeScene& s, Vec3 at) {
    std::vector<double> e;
    for (size_t i = 0; i < s.lights.size(); ++i)
        e.push_back(AngleDeg(r.directions[i], DomeLightDirection(s.lights[i], at)));
    std::sort(e.begin(), e.end());
    return {e[e.size() / 2], e.back()};
}

// The targets for one sphere: median <= 0.5°, worst <= 1.5° against the truth at the origin.
void CheckDirectionTargets(const SphereLightsResult& r, const DomeScene& s) {
    const Errors e = DirectionErrors(r, s, Vec3());
    INFO("median " << e.median << "°, worst " << e.worst << "°");
    CHECK(e.median <= 0.5);
    CHECK(e.worst <= 1.5);
}

DomeScene OrthoScene(BallKind kind) {
    DomeScene s;
    s.camera.width_px = 400;
    s.camera.height_px = 300;
    s.camera.field_width_mm = 200;  // 0.5 mm per pixel: a 25 mm ball is 25 px in radius...
    s.balls.push_back({-40, 20, 22, kind});  // ...this one 44 px
    s.label = true;                          // a white card on the table must not be a sphere
    s.label_mm[0] = 50;
    s.label_mm[1] = -30;
    s.label_mm[2] = 40;
    s.label_mm[3] = 25;
    s.noise_sigma = 0.004;
    s.quantize8 = true;
    s.lights = Spiral(36, 10, 80, 0);
    return s;
}

}  // namespace

TEST_CASE("one glossy black sphere, orthographic: directions within 0.5° median, 1.5° worst", "[lights]") {
    test::ScratchDir dir;
    DomeScene s = OrthoScene(BallKind::Black);
    const auto files = RenderAll(s, dir);
    SphereLightsOptions opt;
    const SphereLightsResult r = EstimateLights(files, opt);
    REQUIRE(r.spheres.size() == 1);  // the white label is not a sphere
    // The silhouette: centre and radius within a quarter pixel of the truth (0.5 mm/px).
    CHECK(std::abs(r.spheres[0].circle.x - 120.0) < 0.25);
    CHECK(std::abs(r.spheres[0].circle.y - 110.0) < 0.25);
    CHECK(std::abs(r.spheres[0].circle.r - 44.0) < 0.25);
    RequireAllLit(r, files);
    size_t clipped = 0;
    for (size_t i = 0; i < files.size(); ++i)
        clipped += r.highlights[i][0].clipped;
    CHECK(clipped > files.size() / 2);  // the test is about clipped highlights
    CheckDirectionTargets(r, s);
}

TEST_CASE("a chrome sphere with a static lamp in it: the moving highlight is the light", "[lights]") {
    test::ScratchDir dir;
    // A 2° light (a small softbox at a metre) mirrored on a 44 px ball is a clipped blob of
    // 1.5 px, which a centroid places to ~0.2 px: about 0.5° of light. At 80 px it is 3 px.
    DomeScene s = OrthoScene(BallKind::Chrome);
    s.camera.field_width_mm = 110;  // 0.275 mm/px: the 22 mm ball is 80 px in radius
    s.balls[0].x_mm = -20;
    s.balls[0].y_mm = 10;
    s.label_mm[0] = 30;
    s.label_mm[1] = -20;
    s.source_deg = 2.0;
    const auto files = RenderAll(s, dir);
    const SphereLightsResult r = EstimateLights(files, SphereLightsOptions{});
    REQUIRE(r.spheres.size() == 1);
    RequireAllLit(r, files);
    CheckDirectionTargets(r, s);
}

TEST_CASE("the dome simulator's mounts, unlit LEDs and vignetting, against closed forms", "[lights][simulator]") {
    // Orthographic, 0.5 mm/px, a chrome ball of 44 px at the origin, no noise, no room lamp.
    DomeScene s;
    s.camera.width_px = 400;
    s.camera.height_px = 300;
    s.camera.field_width_mm = 200;
    s.balls.push_back({0, 0, 22, BallKind::Chrome});
    s.lamp = false;
    s.source_deg = 5.0;  // discs of several pixels on the ball
    s.lights = {{Vec3(0, 0, 1), false, 1.0}, {Normalize(Vec3(0.6, 0, 0.8)), false, 1.0}};
    const double mm = 0.5;
    auto px = [&](double x_mm, double y_mm) { return std::pair<int, int>(int((x_mm + 100) / mm), int((75 - y_mm) / mm)); };
    const Image plain = RenderDome(s, s.lights[0], 1);
    // The mount: the top of the ring's tube (1.55 R out, normal +z) mirrors the zenith light
    // (clipped); its outer flank mirrors the room (0.8 × 0.03) where the table shows 0.38·E.
    s.balls[0].mount = true;
    const Image mounted = RenderDome(s, s.lights[0], 1);
    const auto top = px(1.55 * 22, 0);
    CHECK(plain.at(top.first, top.second, 0) == Approx(0.38 * (1 + 0.15 * std::sin(34.1 / 7) * std::sin(0.0))).margin(0.01));
    CHECK(mounted.at(top.first, top.second, 0) == Approx(1.0));
    const auto flank = px(1.75 * 22, 0);  // tube normal tilted 30° outwards: mirrors the room
    CHECK(mounted.at(flank.first, flank.second, 0) == Approx(0.8 * 0.03).margin(0.002));
    // Unlit LEDs: under light 0, the ball's mirror point of light 1 (normal bisecting +z and
    // l1) shows the dim disc, 0.8·(0.03 + unlit_led); without unlit LEDs the room, 0.8·0.03.
    s.unlit_led = 0.5;
    const Vec3 h = Normalize(Vec3(0.6, 0, 0.8) + Vec3(0, 0, 1));
    const auto dot = px(22 * h.x, 22 * h.y);
    const Image lit0 = RenderDome(s, s.lights[0], 1);
    CHECK(lit0.at(dot.first, dot.second, 0) == Approx(0.8 * (0.03 + 0.5)).margin(0.01));
    CHECK(mounted.at(dot.first, dot.second, 0) == Approx(0.8 * 0.03).margin(0.002));
    // Vignetting: 1 − k·(r/r_corner)², at the corner pixel's centre against the plain render.
    s.balls[0].mount = false;
    s.unlit_led = 0.0;
    s.vignetting = 0.3;
    const Image vig = RenderDome(s, s.lights[0], 1);
    const double rx = 0.5 / 400 - 0.5, ry = (0.5 / 300 - 0.5) * 300.0 / 400.0;
    const double expect = 1.0 - 0.3 * (rx * rx + ry * ry) / (0.25 * (1 + 0.75 * 0.75));
    CHECK(vig.at(0, 0, 0) / plain.at(0, 0, 0) == Approx(expect).epsilon(1e-4));
    CHECK(vig.at(200, 150, 0) / plain.at(200, 150, 0) == Approx(1.0 - 0.3 * (0.25 / 400.0 / 400.0 + 0.25 / 400.0 / 400.0) / 0.390625).epsilon(1e-4));
}

namespace {

// A dome as the real ones (../shared/reference/real-captures.md), a third of the width of a
// 12 MP frame: two balls of ~64 px radius left and right in polished mounts, a pinhole camera
// 280 mm up, 28 LEDs 250 mm away up to 84°, the unlit LEDs as static dots, vignetting, dark
// cloth, a white box in a corner, noise and quality-92 JPEG.
DomeScene MountedDome(BallKind kind) {
    DomeScene s;
    s.camera.width_px = 1536;
    s.camera.height_px = 864;
    s.camera.distance_mm = 280;
    s.camera.focal_mm = 50;
    s.camera.sensor_mm = 36;
    for (double x : {-60.0, 60.0}) {
        DomeBall b{x, x < 0 ? 5.0 : -5.0, 8.2, kind};
        b.mount = true;
        s.balls.push_back(b);
    }
    s.label = true;
    s.label_mm[0] = 80;
    s.label_mm[1] = 45;
    s.label_mm[2] = 20;
    s.label_mm[3] = 14;
    s.lamp = false;
    s.lights = Spiral(28, 5, 84, 250);  // the real domes have 41 (bench/lights.sh MOUNTS=1)
    s.source_mm = 2;
    s.unlit_led = 0.8;
    s.vignetting = 0.3;
    s.gain = 0.05;
    s.noise_sigma = 0.002;
    s.quantize8 = true;
    return s;
}

// The 50 mm lens on a full-frame sensor the pinhole rigs use, and the spheres' diameter.
SphereLightsOptions PinholeOptions(double sphere_mm) {
    SphereLightsOptions o;
    o.focal_mm = 50;
    o.sensor_mm = 36;
    o.sphere_diameter_mm = sphere_mm;
    return o;
}

void CheckMountedDome(BallKind kind) {
    test::ScratchDir dir;
    const DomeScene s = MountedDome(kind);
    const std::vector<std::string> files = RenderAll(s, dir, "dome", 92);
    const SphereLightsResult r = EstimateLights(files, PinholeOptions(16.4));
    REQUIRE(r.spheres.size() == 2);
    for (const SphereFit& f : r.spheres)  // the balls (r ≈ 66 px), not their rings (≈ 128 px)
        CHECK(f.circle.r < 80.0);
    RequireAllLit(r, files);
    CheckDirectionTargets(r, s);
}

}  // namespace

TEST_CASE("a real dome's chrome balls in mounts: the ball, not its ring; every photo lit", "[lights][mounts]") {
    CheckMountedDome(BallKind::Chrome);
}

TEST_CASE("a real dome's black balls in mounts: the ball, not its ring; every photo lit", "[lights][mounts]") {
    CheckMountedDome(BallKind::Black);
}

TEST_CASE("two spheres, pinhole camera, near lights: positions within 3 % of their distance", "[lights]") {
    test::ScratchDir dir;
    DomeScene s;
    s.camera.width_px = 640;
    s.camera.height_px = 426;
    s.camera.distance_mm = 500;
    s.camera.focal_mm = 50;
    s.camera.sensor_mm = 36;  // 360 mm of table across the image
    s.balls.push_back({-120, 60, 20, BallKind::Black});
    s.balls.push_back({120, -60, 20, BallKind::Black});
    s.noise_sigma = 0.003;
    s.quantize8 = true;
    s.lights = Spiral(24, 15, 70, 350);  // a dome of 35 cm radius around the origin
    const auto files = RenderAll(s, dir);
    SphereLightsOptions opt = PinholeOptions(40);
    const SphereLightsResult r = EstimateLights(files, opt);
    REQUIRE(r.spheres.size() == 2);
    INFO(r.positions_note);
    REQUIRE(r.has_positions);
    CHECK(std::abs(r.camera_distance_mm - 500.0) < 5.0);
    double worst = 0.0, worst_dir = 0.0;
    for (size_t i = 0; i < files.size(); ++i) {
        const Vec3 truth = s.lights[i].vec;
        worst = std::max(worst, Length(r.positions_mm[i] - truth) / Length(truth));
        worst_dir = std::max(worst_dir, AngleDeg(r.directions[i], Normalize(truth)));
    }
    INFO("worst position error " << 100 * worst << " % of the distance, direction " << worst_dir << "°");
    CHECK(worst <= 0.03);
    CHECK(worst_dir <= 1.5);
    // Photo 6 seen by sphere 2 only (its detection on sphere 1 excluded): placed where sphere 2's
    // ray meets the dome fitted through the other 23 positions, and the others keep theirs.
    opt.exclude = {{5, 0}};
    const SphereLightsResult one = EstimateLights(files, opt);
    INFO(one.positions_note);
    REQUIRE(one.has_positions);
    CHECK_THAT(one.positions_note, Contains("1 photo(s) with a highlight on one sphere only"));
    CHECK(Length(one.positions_mm[5] - s.lights[5].vec) / Length(s.lights[5].vec) <= 0.03);
    CHECK(Length(one.positions_mm[4] - r.positions_mm[4]) < 1e-9);
}

TEST_CASE("lights: bad input is named", "[lights]") {
    test::ScratchDir dir;
    SECTION("no sphere") {
        DomeScene s = OrthoScene(BallKind::Black);
        s.balls.clear();
        s.lights = Spiral(8, 10, 80, 0);
        const auto files = RenderAll(s, dir);
        CHECK_THROWS_WITH(EstimateLights(files, {}), Contains("no sphere found") && Contains("--sphere"));
    }
    SECTION("a sphere at the image edge") {
        DomeScene s = OrthoScene(BallKind::Black);
        s.balls[0].x_mm = -90;  // 20 px from the left edge, 44 px radius
        s.lights = Spiral(12, 10, 80, 0);
        const auto files = RenderAll(s, dir);
        CHECK_THROWS_WITH(EstimateLights(files, {}), Contains("crosses the image edge"));
    }
    SECTION("photos of different sizes") {
        DomeScene s = OrthoScene(BallKind::Black);
        s.lights = Spiral(6, 10, 80, 0);
        auto files = RenderAll(s, dir);
        s.camera.width_px = 200;
        s.camera.height_px = 150;
        WriteImageSrgb8(files[3], RenderDome(s, s.lights[3], 4));
        CHECK_THROWS_WITH(EstimateLights(files, {}), Contains(files[3]));
    }
    SECTION("a photo without a highlight and one with two") {
        DomeScene s = OrthoScene(BallKind::Black);
        s.lights = Spiral(12, 10, 80, 0);
        auto files = RenderAll(s, dir);
        DomeScene dark = s;
        dark.lights[5].intensity = 0.0;  // the flash did not fire
        WriteImageSrgb8(files[5], RenderDome(dark, dark.lights[5], 6));
        // Two lights at once: the sum of two photos.
        Image a = RenderDome(s, s.lights[7], 8), b = RenderDome(s, s.lights[2], 3);
        for (size_t k = 0; k < a.pixels.size(); ++k)
            a.pixels[k] = std::min(1.0f, a.pixels[k] + b.pixels[k]);
        WriteImageSrgb8(files[7], a);
        const SphereLightsResult r = EstimateLights(files, {});
        CHECK_THAT(r.problems[5], Contains("no highlight"));
        CHECK_THAT(r.problems[7], Contains("two highlights"));
        for (size_t i = 0; i < files.size(); ++i)
            if (i != 5 && i != 7)
                CHECK(r.problems[i].empty());
    }
}

TEST_CASE("relative intensities from a matte region of the table", "[lights]") {
    test::ScratchDir dir;
    DomeScene s = OrthoScene(BallKind::Black);
    s.label = false;
    s.lights = Spiral(16, 10, 70, 0);
    // A flash whose output varies from shot to shot, by up to ±40 %.
    for (size_t i = 0; i < s.lights.size(); ++i)
        s.lights[i].intensity = 0.6 + 0.8 * std::fmod(0.618034 * double(i + 1), 1.0);
    const auto files = RenderAll(s, dir);
    SphereLightsOptions opt;
    // 60 x 40 px of table right of the ball, beyond its shadows (the ball's 44 px at x = 120).
    opt.intensity_roi[0] = 280;
    opt.intensity_roi[1] = 60;
    opt.intensity_roi[2] = 60;
    opt.intensity_roi[3] = 40;
    const SphereLightsResult r = EstimateLights(files, opt);
    std::vector<double> truth;
    for (const DomeLight& l : s.lights)
        truth.push_back(l.intensity);
    std::vector<double> sorted = truth;
    std::sort(sorted.begin(), sorted.end());
    const double med = sorted[sorted.size() / 2];
    double worst = 0.0;
    for (size_t i = 0; i < files.size(); ++i)
        worst = std::max(worst, std::abs(r.intensities[i] / (truth[i] / med) - 1.0));
    // 8-bit quantisation of a mid-grey table and the directions' own error: 1 % is ample.
    INFO("worst relative intensity error " << 100 * worst << " %");
    CHECK(worst <= 0.01);
}
