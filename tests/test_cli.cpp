// SPDX-License-Identifier: MIT
// End-to-end tests of the `screenlit` executable: outputs, exit codes, one-line errors,
// and no partial output on failure.
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "test_util.h"

using namespace screenlit;
namespace fs = std::filesystem;

namespace {

struct Result {
    int code;
    std::string out;  // stdout and stderr together
};

Result Run(const std::string& args) {
    std::string cmd = std::string("SCREENLIT_NO_PROGRESS=1 ") + SCREENLIT_CLI + " " + args + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    REQUIRE(p);
    std::string out;
    std::array<char, 4096> buf;
    size_t n;
    while ((n = fread(buf.data(), 1, buf.size(), p)) > 0)
        out.append(buf.data(), n);
    int status = pclose(p);
    return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

size_t CountEntries(const std::string& dir) {
    return size_t(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

bool IsOneLineError(const std::string& out) {
    return out.rfind("screenlit: error: ", 0) == 0 && out.find('\n') == out.size() - 1;
}

}  // namespace

TEST_CASE("plan writes patterns, capture.json and lights.lp", "[cli]") {
    test::ScratchDir d;
    Result r = Run("plan --config " + test::SampleConfig("single_monitor.json") + " --out " + (d / "p"));
    INFO(r.out);
    REQUIRE(r.code == 0);
    CHECK(CountEntries(d / "p/patterns") == 25);  // 24 shots + black
    LightSet s = ReadCaptureJson(d / "p/capture.json");
    CHECK(s.lights.size() == 24);
    CHECK(ReadLp(d / "p/lights.lp").lights.size() == 24);
    CHECK(CountEntries(d.Path()) == 1);  // no temporary left behind
    // An existing output is refused, then replaced with --force.
    Result again = Run("plan --config " + test::SampleConfig("single_monitor.json") + " --out " + (d / "p"));
    CHECK(again.code != 0);
    CHECK(IsOneLineError(again.out));
    CHECK_THAT(again.out, Catch::Contains("already exists"));
    CHECK(Run("plan --force --config " + test::SampleConfig("dual_monitor.json") + " --out " + (d / "p")).code == 0);
    CHECK(CountEntries(d / "p/patterns") == 66);
}

TEST_CASE("plan with a bad config: one line naming file and key, no output folder", "[cli][errors]") {
    test::ScratchDir d;
    std::ofstream(d / "bad.json") << R"({"monitors": [{"size_mm": [400, 300], "center_mm": [0, 0, 300]}],
                                         "patches": {"grid": {"rows": 2, "cols": 2}}})";
    Result r = Run("plan --config " + (d / "bad.json") + " --out " + (d / "out"));
    CHECK(r.code != 0);
    CHECK(IsOneLineError(r.out));
    CHECK_THAT(r.out, Catch::Contains("bad.json: monitors[0].resolution_px: missing key"));
    CHECK(!fs::exists(d / "out"));
    CHECK(CountEntries(d.Path()) == 1);
    // Output under a non-folder: unwritable.
    Result u = Run("plan --config " + test::SampleConfig("single_monitor.json") + " --out /dev/null/plan");
    CHECK(u.code != 0);
    CHECK(IsOneLineError(u.out));
    // Unknown options and commands are usage errors.
    CHECK(Run("plan --config x --out y --bogus").code == 2);
    CHECK(Run("frobnicate").code == 2);
    CHECK(Run("plan --help").code == 0);
}

TEST_CASE("simulate writes a capture with ground truth; bad names leave nothing", "[cli]") {
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("single_monitor.json");
    Result r = Run("simulate --config " + cfg + " --scene sphere --material matte --out " + (d / "s"));
    INFO(r.out);
    REQUIRE(r.code == 0);
    LightSet s = ReadCaptureJson(d / "s/capture.json");
    REQUIRE(s.lights.size() == 24);
    CHECK(s.black_frame == "images/black.exr");
    CHECK(fs::exists(s.Resolve(s.black_frame)));
    for (const LightSample& l : s.lights)
        CHECK(fs::exists(s.Resolve(l.file)));
    Image n = ReadImage(d / "s/truth/normal.exr");
    CHECK(n.width == 256);
    CHECK(n.channels == 3);
    CHECK(fs::exists(d / "s/truth/albedo.exr"));
    CHECK(fs::exists(d / "s/truth/scene.json"));

    Result t = Run("simulate --config " + cfg + " --scene sphere --material matte --light 0,0,1 -o " + (d / "t.exr"));
    REQUIRE(t.code == 0);
    Image ti = ReadImage(d / "t.exr");
    Image albedo = ReadImage(d / "s/truth/albedo.exr");
    // At the apex n = +z, so the truth under a zenith light is the albedo.
    CHECK(ti.at(128, 96, 0) == Approx(albedo.at(128, 96, 0)).epsilon(1e-3));

    Result bad = Run("simulate --config " + cfg + " --scene teapot --out " + (d / "x"));
    CHECK(bad.code != 0);
    CHECK(IsOneLineError(bad.out));
    CHECK_THAT(bad.out, Catch::Contains("unknown scene 'teapot'"));
    CHECK(!fs::exists(d / "x"));
    Result zero = Run("simulate --config " + cfg + " --light 0,0,0 -o " + (d / "z.exr"));
    CHECK(zero.code != 0);
    CHECK(IsOneLineError(zero.out));
    CHECK(!fs::exists(d / "z.exr"));
    CHECK(Run("simulate --config " + cfg + " --light 1,x,2 -o " + (d / "z.exr")).code != 0);
    CHECK(CountEntries(d.Path()) == 2);  // s/ and t.exr: no temporaries
}
