// SPDX-License-Identifier: MIT
// .lp reading: the RTIBuilder/relight convention and its bad inputs.
#include <catch2/catch.hpp>

#include <fstream>

#include "screenlit/error.h"
#include "screenlit/light_set.h"
#include "test_util.h"

using namespace screenlit;

namespace {

std::string Write(const test::ScratchDir& d, const std::string& text) {
    std::string p = d / "lights.lp";
    std::ofstream(p, std::ios::binary) << text;
    return p;
}

}  // namespace

TEST_CASE(".lp files are read and normalised, CRLF and spaces in names included", "[lp]") {
    test::ScratchDir d;
    std::string p = Write(d, "3\r\nimg 1.jpg 0 0 2\r\n/abs/img2.jpg 0.6 0 0.8\r\nC:\\shoot\\jpeg-exports\\img3.jpg 0.3 0.4 0.866\r\n\r\n");
    LightSet s = ReadLp(p);
    REQUIRE(s.lights.size() == 3);
    CHECK(s.lights[0].file == "img 1.jpg");
    CHECK(s.lights[0].direction.z == Approx(1.0));
    CHECK(Length(s.lights[2].direction) == Approx(1.0));
    CHECK(s.Resolve("img 1.jpg") == d / "img 1.jpg");
    CHECK(s.Resolve("/abs/img2.jpg") == "/abs/img2.jpg");
    CHECK(s.Resolve(s.lights[2].file) == d / "img3.jpg");
    // Writing and reading back keeps the vectors.
    std::ofstream(d / "again.lp") << LpText(s);
    LightSet t = ReadLp(d / "again.lp");
    CHECK(Length(t.lights[2].direction - s.lights[2].direction) < 1e-8);
}

TEST_CASE("The shared lion capture's .lp reads", "[lp][shared]") {
    const std::string p = std::string(SCREENLIT_SHARED_DIR) + "/data/lion-real-rti/lights.lp";
    if (!std::ifstream(p)) {
        WARN("skipped: " << p << " is absent (a fresh clone has no ../shared)");
        return;
    }
    LightSet s = ReadLp(p);
    CHECK(s.lights.size() == 240);
    int within45 = 0;
    for (const LightSample& l : s.lights)
        within45 += ZenithDeg(l.direction) <= 45.0;
    CHECK(within45 == 104);
}

TEST_CASE("Bad .lp files give one-line errors naming file and line", "[lp][errors]") {
    test::ScratchDir d;
    CHECK_THROWS_WITH(ReadLp(Write(d, "3\na.jpg 0 0 1\nb.jpg 0 0 1\n")),
                      Catch::EndsWith("lights.lp: the first line says 3 lights but the file has 2"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "1\na.jpg 0 0 1\nb.jpg 0 0 1\n")),
                      Catch::Contains("says 1 lights but the file has more lines"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "2\na.jpg 0 0 1\nb.jpg 0 0 0\n")),
                      Catch::EndsWith("lights.lp: line 3: zero or invalid light vector"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "1\na.jpg nan 0 1\n")), Catch::Contains("line 2: zero or invalid light vector"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "1\na.jpg 0.5 0 -0.5\n")), Catch::Contains("line 2: light at or below the horizon"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "1\na.jpg 0 x 1\n")), Catch::Contains("line 2: 'x' is not a number"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "99999999999\n")), Catch::Contains("out of range"));
    CHECK_THROWS_WITH(ReadLp(Write(d, "")), Catch::Contains("empty light file"));
    CHECK_THROWS_WITH(ReadLp(d / "missing.lp"), Catch::EndsWith("missing.lp: cannot open light file"));
}
