// SPDX-License-Identifier: MIT
// Capture configuration: the sample configs load, monitor geometry is right, and bad
// input fails with a message that names the file and the key.
#include <catch2/catch.hpp>

#include <nlohmann/json.hpp>

#include "screenlit/capture_config.h"
#include "screenlit/error.h"
#include "test_util.h"

using namespace screenlit;
using nlohmann::json;

namespace {

json BaseConfig() {
    return json::parse(R"({
      "monitors": [{"size_mm": [400, 300], "resolution_px": [800, 600], "center_mm": [0, 0, 300]}],
      "patches": {"grid": {"rows": 2, "cols": 3}}
    })");
}

std::string ErrorOf(const json& j) {
    try {
        ParseCaptureConfig(j.dump(), "cfg.json");
    } catch (const Error& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST_CASE("Sample configurations load", "[config]") {
    CaptureConfig one = LoadCaptureConfig(test::SampleConfig("single_monitor.json"));
    REQUIRE(one.monitors.size() == 1);
    CHECK(one.patches.size() == 24);
    CaptureConfig two = LoadCaptureConfig(test::SampleConfig("dual_monitor.json"));
    REQUIRE(two.monitors.size() == 2);
    CHECK(two.patches.size() == 32);
    CaptureConfig gc = LoadCaptureConfig(test::SampleConfig("single_monitor_graycard.json"));
    CHECK(gc.gray_card.present);
    CHECK(gc.gray_card.reflectance == 0.18);
    CHECK(gc.monitors[0].white_rgb[2] == 0.64);
    // The flanking monitors face the object.
    for (const Monitor& m : two.monitors)
        CHECK(Dot(m.normal, Normalize(-m.center_mm)) == Approx(1.0));
}

TEST_CASE("Monitor pixel grid maps to millimetres in the object frame", "[config]") {
    CaptureConfig cfg = ParseCaptureConfig(BaseConfig().dump(), "cfg.json");
    const Monitor& m = cfg.monitors[0];
    // Facing −z from the camera side: screen-right is −x, screen-up is +y.
    Vec3 tl = m.PixelToMm(0, 0), br = m.PixelToMm(800, 600), c = m.PixelToMm(400, 300);
    CHECK(tl.x == Approx(200));
    CHECK(tl.y == Approx(150));
    CHECK(br.x == Approx(-200));
    CHECK(br.y == Approx(-150));
    CHECK(c.z == Approx(300));
    CHECK(Length(m.Right() - Vec3(-1, 0, 0)) < 1e-12);
    Quad q = m.RectCorners({0, 0, 400, 300});
    CHECK(Length(q[2] - Vec3(0, 0, 300)) < 1e-9);
}

TEST_CASE("Grid patches are centred in their cells and stay on screen", "[config]") {
    json j = BaseConfig();
    j["patches"]["grid"]["fill"] = 0.5;
    CaptureConfig cfg = ParseCaptureConfig(j.dump(), "cfg.json");
    REQUIRE(cfg.patches.size() == 6);
    for (const PatchSpec& p : cfg.patches) {
        CHECK(p.rect.w == 133);
        CHECK(p.rect.h == 150);
        CHECK(p.rect.x >= 0);
        CHECK(p.rect.x + p.rect.w <= 800);
    }
    CHECK(cfg.patches[0].rect.x + cfg.patches[0].rect.w / 2 == Approx(800 / 6.0).margin(1));
}

TEST_CASE("Bad configurations name the file and the key", "[config][errors]") {
    json j = BaseConfig();
    j["monitors"][0].erase("size_mm");
    CHECK(ErrorOf(j) == "cfg.json: monitors[0].size_mm: missing key");

    j = BaseConfig();
    j["monitors"][0]["center_mm"] = {0, 0, -200};
    CHECK_THAT(ErrorOf(j), Catch::StartsWith("cfg.json: monitors[0].center_mm: monitor is behind the object"));

    j = BaseConfig();
    j["monitors"][0]["normal"] = {0, 0, 1};
    CHECK_THAT(ErrorOf(j), Catch::Contains("faces away from the object"));

    j = BaseConfig();
    j["patches"] = json::parse(R"({"list": [{"monitor": 0, "rect_px": [700, 500, 200, 50]}]})");
    CHECK_THAT(ErrorOf(j), Catch::StartsWith("cfg.json: patches.list[0].rect_px: patch lies off-screen"));

    j = BaseConfig();
    j["patches"] = json::parse(R"({"list": [{"monitor": 0, "rect_px": [10, 10, 0, 50]}]})");
    CHECK_THAT(ErrorOf(j), Catch::Contains("zero-size patch"));

    j = BaseConfig();
    j["patches"]["grid"]["size_px"] = {0, 10};
    CHECK_THAT(ErrorOf(j), Catch::Contains("patches.grid.size_px: zero-size patch"));

    j = BaseConfig();
    j["monitors"][0]["resolution_px"] = {"800", 600};
    CHECK(ErrorOf(j) == "cfg.json: monitors[0].resolution_px[0]: expected a number");

    j = BaseConfig();
    j["monitrs"] = 1;
    CHECK_THAT(ErrorOf(j), Catch::StartsWith("cfg.json: (top level): unknown key 'monitrs'"));

    j = BaseConfig();
    j["light_model"] = "point";
    CHECK_THAT(ErrorOf(j), Catch::Contains("light_model: unknown light model 'point'"));

    j = BaseConfig();
    j["monitors"][0]["white_level"] = 300;
    CHECK_THAT(ErrorOf(j), Catch::Contains("monitors[0].white_level: value 300 out of range"));

    j = BaseConfig();
    j["gray_card"] = json::parse(R"({"roi_px": [240, 10, 40, 40]})");  // the camera is 256 px wide
    CHECK_THAT(ErrorOf(j), Catch::StartsWith("cfg.json: gray_card.roi_px: the card's rectangle is empty or not inside"));

    j = BaseConfig();
    j["gray_card"] = json::parse(R"({"roi_px": [10, 10, 40, 40], "reflectance": 0})");
    CHECK_THAT(ErrorOf(j), Catch::Contains("gray_card.reflectance: value 0 out of range"));

    j = BaseConfig();
    j["color"] = json::parse(R"({"ocio_config": "calib/config.ocio"})");
    CHECK_THAT(ErrorOf(j), Catch::StartsWith("cfg.json: color: missing 'input_colorspace'"));

    j = BaseConfig();
    j["monitors"][0]["white_rgb"] = {1.0, 0.0, 0.5};
    CHECK_THAT(ErrorOf(j), Catch::Contains("monitors[0].white_rgb[1]: value 0 out of range"));

    CHECK_THAT(std::string([] {
                   try { ParseCaptureConfig("{\"monitors\": [", "cfg.json"); } catch (const Error& e) { return std::string(e.what()); }
                   return std::string();
               }()),
               Catch::StartsWith("cfg.json: not valid JSON"));
    CHECK_THROWS_WITH(LoadCaptureConfig("/nonexistent/cfg.json"),
                      "/nonexistent/cfg.json: cannot open configuration file");
}
