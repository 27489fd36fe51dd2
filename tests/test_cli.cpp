// SPDX-License-Identifier: MIT
// End-to-end tests of the `screenlit` executable: outputs, exit codes, one-line errors,
// and no partial output on failure.
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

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

/// RMSE on the 0-255 scale of two linear images over the rectangle [x0, x1) × [y0, y1).
double RegionRmse(const Image& a, const Image& b, int x0, int y0, int x1, int y1) {
    double sq = 0;
    int n = 0;
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x)
            for (int c = 0; c < 3; ++c, ++n)
                sq += std::pow(255.0 * (a.at(x, y, c) - b.at(x, y, c)), 2);
    return std::sqrt(sq / n);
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

TEST_CASE("fit, info, relight and eval on a simulated matte sphere", "[cli][fit]") {
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("single_monitor.json");
    REQUIRE(Run("simulate --config " + cfg + " --scene sphere --material matte --out " + (d / "s")).code == 0);
    Result f = Run("fit " + (d / "s/capture.json") + " -o " + (d / "m.rexr"));
    INFO(f.out);
    REQUIRE(f.code == 0);
    CHECK_THAT(f.out, Catch::Contains("HSH order"));
    Result info = Run("info " + (d / "m.rexr"));
    CHECK(info.code == 0);
    CHECK_THAT(info.out, Catch::Contains("sampled lights  24"));
    // Relit under a light inside the sampled cone vs the simulator's truth, near the
    // apex (the light varies across the object: docs/capture.md).
    REQUIRE(Run("relight " + (d / "m.rexr") + " --light 0.2,0.1,0.97 -o " + (d / "r.exr")).code == 0);
    REQUIRE(Run("simulate --config " + cfg + " --scene sphere --material matte --light 0.2,0.1,0.97 -o " + (d / "t.exr")).code == 0);
    Image r = ReadImage(d / "r.exr"), t = ReadImage(d / "t.exr");
    CHECK(RegionRmse(r, t, 108, 76, 148, 116) < 2.5);
    // Issue 3's target, relit within 1.0 of the truth inside the sampled cone: over the
    // inner 60 % of the sphere's radius (±32 px about the apex) — the light field is taken on
    // the surface estimated from the normals (measured 0.51; on the plane z = 0, 1.29).
    CHECK(RegionRmse(r, t, 96, 64, 160, 128) < 1.0);
    // Normals near the apex point up.
    REQUIRE(Run("relight " + (d / "m.rexr") + " --mode normal -o " + (d / "n.exr")).code == 0);
    Image nm = ReadImage(d / "n.exr");
    CHECK(nm.at(128, 96, 2) > 0.999f);
    CHECK(Run("relight " + (d / "m.rexr") + " --light 0.5,0.3,0.8 -o " + (d / "r.png")).code == 0);
    CHECK(ReadImage(d / "r.png").width == 256);
    Result e = Run("eval " + (d / "m.rexr") + " " + (d / "s/capture.json") + " --csv " + (d / "e.csv"));
    INFO(e.out);
    REQUIRE(e.code == 0);
    const size_t at = e.out.rfind("rmse ");
    REQUIRE(at != std::string::npos);
    const double rmse = std::stod(e.out.substr(at + 5));
    // On its own photos, relit under the light each pixel received (the near-field light
    // field), eval reproduces the fit's own RMSE (that one on every 8th row): within 10 %.
    const std::string said = "fits its photos with RMSE ";
    const size_t fr = f.out.find(said);
    REQUIRE(fr != std::string::npos);
    const double fit_rmse = std::stod(f.out.substr(fr + said.size()));
    CHECK(rmse > 0.0);
    CHECK(rmse == Approx(fit_rmse).epsilon(0.1));
    std::ifstream csv(d / "e.csv");
    std::string header;
    std::getline(csv, header);
    CHECK(header == "model,zenith_min,zenith_max,count,rmse");
}

TEST_CASE("The compact layout (the default) keeps the full layout's accuracy at a fraction of its size",
          "[cli][fit][compact]") {
    // Held out: five directions between pairs of the monitor's lights (inside the sampled hull),
    // each rendered by the simulator as ground truth (clipped to 1 as the 8-bit photos are).
    const char* held[] = {"-0.125249,-0.232062,0.964603", "0.343875,0.113539,0.932126", "-0.120304,-0.119927,0.985467",
                          "0.127926,0.113929,0.985218", "-0.121178,-0.003633,0.992624"};
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("single_monitor.json");
    struct Scene {
        std::string name, args;
    } scenes[] = {{"matte", "--scene sphere --material matte"},
                  {"glossy", "--scene relief --material glossy --noise 0.003 --photo-format png"}};
    for (const Scene& sc : scenes) {
        INFO(sc.name);
        const std::string s = d / sc.name;
        REQUIRE(Run("simulate --config " + cfg + " " + sc.args + " --out " + s).code == 0);
        Result c = Run("fit " + s + "/capture.json -o " + s + "/c.rexr");
        INFO(c.out);
        REQUIRE(c.code == 0);
        CHECK_THAT(c.out, Catch::Contains("compact layout: "));
        REQUIRE(Run("fit " + s + "/capture.json --layout full -o " + s + "/f.rexr").code == 0);
        CHECK_THAT(Run("info " + s + "/c.rexr").out, Catch::Contains("layout          compact"));
        double sq_c = 0, sq_f = 0;
        for (const char* l : held) {
            const std::string scene = sc.args.substr(0, sc.args.find(" --noise"));
            REQUIRE(Run("simulate --config " + cfg + " " + scene + " --light " + l + " -o " + s + "/t.exr").code == 0);
            REQUIRE(Run("relight " + s + "/c.rexr --light " + l + " -o " + s + "/rc.exr --force").code == 0);
            REQUIRE(Run("relight " + s + "/f.rexr --light " + l + " -o " + s + "/rf.exr --force").code == 0);
            Image t = ReadImage(s + "/t.exr");
            for (float& v : t.pixels)
                v = std::min(v, 1.0f);
            const double ec = RegionRmse(ReadImage(s + "/rc.exr"), t, 0, 0, t.width, t.height);
            const double ef = RegionRmse(ReadImage(s + "/rf.exr"), t, 0, 0, t.width, t.height);
            sq_c += ec * ec;
            sq_f += ef * ef;
            fs::remove(s + "/t.exr");
        }
        const double rc = std::sqrt(sq_c / 5), rf = std::sqrt(sq_f / 5);
        const double bytes_c = double(fs::file_size(s + "/c.rexr")), bytes_f = double(fs::file_size(s + "/f.rexr"));
        INFO("held-out RMSE compact " << rc << ", full " << rf << "; bytes " << bytes_c << " vs " << bytes_f);
        // Issue 16's bar: within +0.2 of the full layout (measured 3.32 vs 3.20 on the matte
        // sphere; 21.39 vs 21.42 on the noisy glossy relief, which has a reflectance layer), and a
        // fraction of its size (measured 1/13; the relief 1/3.9: its four lobe channels are in
        // both layouts, and with the lobes out of the samples the full layout's order is lower,
        // its file 3.4 MB instead of 5.1; without the layer it was 1/7).
        CHECK(rc <= rf + 0.2);
        CHECK(bytes_c < bytes_f / (sc.name == "matte" ? 4 : 3.5));
    }
}

TEST_CASE("fit and relight refuse bad input with one line", "[cli][fit][errors]") {
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("single_monitor.json");
    REQUIRE(Run("simulate --config " + cfg + " --scene sphere --material matte --out " + (d / "s")).code == 0);
    Result o5 = Run("fit " + (d / "s/capture.json") + " --order 5 -o " + (d / "x.rexr"));
    CHECK(o5.code != 0);
    CHECK(IsOneLineError(o5.out));
    CHECK_THAT(o5.out, Catch::Contains("order 5 needs at least 36 photos; this capture has 24 (order 3 fits)"));
    CHECK(!fs::exists(d / "x.rexr"));
    // A photo of another size.
    Image small(10, 10, 3);
    WriteImage(d / "s/images/004.exr", small, PixelType::Float);
    Result sz = Run("fit " + (d / "s/capture.json") + " -o " + (d / "x.rexr"));
    CHECK(IsOneLineError(sz.out));
    CHECK_THAT(sz.out, Catch::Contains("004.exr: size 10x10 differs from the first photo's 256x192"));
    CHECK(!fs::exists(d / "x.rexr"));
    std::ofstream(d / "fake.rexr") << "nope";
    Result nr = Run("relight " + (d / "fake.rexr") + " --light 0,0,1 -o " + (d / "o.exr"));
    CHECK(IsOneLineError(nr.out));
    CHECK_THAT(nr.out, Catch::Contains("not an OpenEXR file"));
    CHECK(Run("relight " + (d / "fake.rexr") + " --mode shiny -o " + (d / "o.exr")).code != 0);
    // Count mismatch in an .lp.
    std::ofstream(d / "bad.lp") << "3\nimages/000.exr 0 0 1\n";
    Result lp = Run("fit " + (d / "bad.lp") + " -o " + (d / "x.rexr"));
    CHECK(IsOneLineError(lp.out));
    CHECK_THAT(lp.out, Catch::Contains("the first line says 3 lights but the file has 1"));
    // Never the input as output.
    Result in = Run("relight " + (d / "fake.rexr") + " -o " + (d / "fake.rexr") + " --force");
    CHECK(in.code != 0);
    CHECK(fs::file_size(d / "fake.rexr") == 4);
}

TEST_CASE("Near-field light field: relief normals are right across the whole object", "[cli][fit]") {
    // One light per photo (at the object point) tilted these normals by 15.8° (median);
    // the light field computed from the patch corners brings them to ~0.
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("single_monitor.json");
    REQUIRE(Run("simulate --config " + cfg + " --scene relief --material matte --out " + (d / "s")).code == 0);
    REQUIRE(Run("fit " + (d / "s/capture.json") + " -o " + (d / "m.rexr")).code == 0);
    REQUIRE(Run("relight " + (d / "m.rexr") + " --mode normal -o " + (d / "n.exr")).code == 0);
    const Image truth = ReadImage(d / "s/truth/normal.exr");
    auto sorted_errors = [&](const std::string& file) {
        Image fit = ReadImage(file);
        std::vector<double> err;
        for (int y = 0; y < fit.height; ++y)
            for (int x = 0; x < fit.width; ++x) {
                Vec3 a(fit.at(x, y, 0), fit.at(x, y, 1), fit.at(x, y, 2));
                Vec3 b(truth.at(x, y, 0), truth.at(x, y, 1), truth.at(x, y, 2));
                err.push_back(AngleDeg(a, b));
            }
        std::sort(err.begin(), err.end());
        return err;
    };
    std::vector<double> err = sorted_errors(d / "n.exr");
    CHECK(err[err.size() / 2] < 0.2);       // median (measured 0.00°)
    CHECK(err[err.size() * 9 / 10] < 0.5);  // 90th percentile (measured 0.13°)
    REQUIRE(Run("fit " + (d / "s/lights.lp") + " -o " + (d / "far.rexr")).code == 0);
    REQUIRE(Run("relight " + (d / "far.rexr") + " --mode normal -o " + (d / "far.exr")).code == 0);
    std::vector<double> far = sorted_errors(d / "far.exr");
    CHECK(far[far.size() / 2] > 5.0);  // measured 15.8°
}

TEST_CASE("The Lambert prior tames HSH extrapolation beyond the sampled cone", "[cli][fit][blend]") {
    // Matte sphere, monitor lights within ~30° of the camera axis; a light at 70° zenith.
    // The truth is Lambertian, so a pull towards each pixel's lobe must bring the HSH term
    // itself (--mode hsh, no blending) closer to it than plain regularised HSH.
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("single_monitor.json");
    REQUIRE(Run("simulate --config " + cfg + " --scene sphere --material matte --out " + (d / "s")).code == 0);
    REQUIRE(Run("fit " + (d / "s/capture.json") + " -o " + (d / "prior.rexr")).code == 0);
    REQUIRE(Run("fit " + (d / "s/capture.json") + " --lambert-prior 0 -o " + (d / "plain.rexr")).code == 0);
    const std::string L = " --light 0.66,0.66,0.342";  // 70° from zenith
    REQUIRE(Run("simulate --config " + cfg + " --scene sphere --material matte" + L + " -o " + (d / "t.exr")).code == 0);
    for (const char* m : {"prior", "plain"})
        REQUIRE(Run("relight " + (d / (std::string(m) + ".rexr")) + L + " --mode hsh -o " +
                    (d / (std::string(m) + ".exr"))).code == 0);
    REQUIRE(Run("relight " + (d / "prior.rexr") + L + " -o " + (d / "blend.exr")).code == 0);
    const Image t = ReadImage(d / "t.exr");
    // The sphere's central disc, whose normals face the light partly (no table, no rim).
    const double prior = RegionRmse(ReadImage(d / "prior.exr"), t, 98, 66, 158, 126);
    const double plain = RegionRmse(ReadImage(d / "plain.exr"), t, 98, 66, 158, 126);
    const double blend = RegionRmse(ReadImage(d / "blend.exr"), t, 98, 66, 158, 126);
    INFO("hsh with prior " << prior << ", plain " << plain << ", blend " << blend);
    CHECK(prior < 0.7 * plain);
    // 70° is beyond the blend width: relit is the Lambert model from photometric stereo,
    // whose normals are within ~1° here, so relit is close to the truth.
    CHECK(blend < 3.0);
}

TEST_CASE("study reports RMSE per zenith bin and model, and refuses bad cones", "[cli][study]") {
    test::ScratchDir d;
    const std::string cfg = test::SampleConfig("dual_monitor.json");
    REQUIRE(Run("simulate --config " + cfg + " --scene sphere --material matte --out " + (d / "s")).code == 0);
    const std::string in = d / "s/lights.lp";
    Result r = Run("study " + in + " --fit-below 45 --max-order 2 --csv " + (d / "st.csv") + " --plot " + (d / "st.png"));
    INFO(r.out);
    REQUIRE(r.code == 0);
    std::ifstream csv(d / "st.csv");
    std::string line;
    std::getline(csv, line);
    CHECK(line == "model,zenith_min,zenith_max,count,rmse");
    std::map<std::string, int> rows;
    while (std::getline(csv, line)) {
        std::stringstream ss(line);
        std::string model, f;
        std::getline(ss, model, ',');
        std::vector<double> v;
        while (std::getline(ss, f, ','))
            v.push_back(std::stod(f));
        REQUIRE(v.size() == 4);
        CHECK(std::isfinite(v[3]));
        CHECK(v[3] >= 0.0);
        CHECK(v[1] > v[0]);
        CHECK(v[2] >= 1.0);
        CHECK((v[1] == 90.0 || std::fmod(v[1], 5.0) == 0.0));
        rows[model]++;
    }
    CHECK(rows.size() == 5);  // hsh1 hsh2 paper lambert blend
    CHECK(rows["blend"] == 5);  // held out 23, 27, 39, 41 deg: 3 bins; beyond 56-72 deg: 2 bins
    for (const char* m : {"hsh1", "hsh2", "paper", "lambert", "blend"})
        CHECK(rows[m] > 0);
    // Beyond the cone each bin (and the overall line) says how the default compares with the
    // better of the paper's blend and Lambert.
    CHECK_THAT(r.out, Catch::Contains("vs ref"));
    size_t percents = 0;
    for (size_t p = r.out.find('%'); p != std::string::npos; p = r.out.find('%', p + 1))
        ++percents;
    CHECK(percents == 3);  // 2 bins beyond, and all of them
    const Image plot = ReadImage(d / "st.png");
    CHECK(plot.width >= 800);
    // Bad cones: one line, no output.
    for (const char* deg : {"0", "90", "-5", "120"}) {
        Result b = Run("study " + in + " --fit-below " + deg + " --csv " + (d / "b.csv"));
        CHECK(b.code != 0);
        CHECK(IsOneLineError(b.out));
        CHECK_THAT(b.out, Catch::Contains("outside (0, 90)"));
    }
    Result few = Run("study " + in + " --fit-below 1 --csv " + (d / "b.csv"));
    CHECK(IsOneLineError(few.out));
    CHECK_THAT(few.out, Catch::Contains("the smallest model (hsh1) needs 4"));
    CHECK(!fs::exists(d / "b.csv"));
    // Every light inside: interpolation only, said so.
    Result all = Run("study " + in + " --fit-below 89 --max-order 1");
    CHECK(all.code == 0);
    CHECK_THAT(all.out, Catch::Contains("note: no lights beyond 89 deg"));
    CHECK_THAT(all.out, !Catch::Contains("nan"));
}
