// SPDX-License-Identifier: MIT
// The viewer's pyramid without a browser: a full-resolution view read on demand gives relight's
// codes exactly, a coarser level is the relight of the 2×2-averaged model, the preview is shown
// at the default light while the model loads and nothing else is, bad views are refused, a
// removed file is said.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "screenlit/error.h"
#include "screenlit/relight.h"
#include "screenlit/rti_formats.h"
#include "screenlit/view_pyramid.h"

using namespace screenlit;

namespace {

// A 300×200 full-layout order-2 file with smooth coefficients, tilted normals, varying albedo.
std::string WriteFile(const std::filesystem::path& dir) {
    std::filesystem::create_directories(dir);
    RexrHeader h;
    h.width = 300;
    h.height = 200;
    h.order = 2;
    h.light_directions = {Vec3(0, 0, 1), Normalize(Vec3(0.3, 0.1, 0.9)), Normalize(Vec3(-0.3, 0.3, 0.9))};
    h.sampled_cone_deg = 30;
    h.blend_width_deg = 15;
    h.default_light = Normalize(Vec3(0.05, 0.1, 1));
    RexrBand b;
    b.Resize(0, h.height, h.width, h.Terms());
    const size_t n = b.Pixels();
    for (int q = 0; q < h.Terms() * 3; ++q)
        for (size_t p = 0; p < n; ++p) {
            const double x = double(p % 300) / 300, y = double(p / 300) / 200;
            b.coeff[size_t(q) * n + p] = float((q < 3 ? 0.7 : 0.05) * (1 + 0.5 * std::sin(9 * x * (q % 5 + 1) + 4 * y)));
        }
    for (size_t p = 0; p < n; ++p) {
        const double x = double(p % 300) / 300 - 0.5, y = double(p / 300) / 200 - 0.5;
        const Vec3 nn = Normalize(Vec3(0.6 * std::sin(20 * x), -0.4 * y, 1.0));
        b.normal[p] = float(nn.x);
        b.normal[n + p] = float(nn.y);
        b.normal[2 * n + p] = float(nn.z);
        for (int c = 0; c < 3; ++c) {
            b.albedo[c * n + p] = float(0.3 + 0.15 * c + 0.2 * x);
            b.preview[c * n + p] = float(0.4 + 0.1 * y);
        }
    }
    const std::string path = (dir / "v.rexr").string();
    RexrWriter w(path, h, true);
    w.WriteBand(b);
    w.Finish();
    return path;
}

ViewRequest View(double x0, double y0, double scale, int w, int h, Vec3 l, RelightMode m = RelightMode::Relit) {
    ViewRequest r;
    r.x0 = x0;
    r.y0 = y0;
    r.scale = scale;
    r.out_w = w;
    r.out_h = h;
    r.light = Normalize(l);
    r.mode = m;
    return r;
}

}  // namespace

TEST_CASE("view: the pyramid's views are relight's pixels, at full resolution and averaged", "[view]") {
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "screenlit-test-view";
    const std::string path = WriteFile(dir);
    // A budget of one byte keeps only the coarsest level: every finer one is read on demand.
    ViewPyramid p(OpenRelightable(path), path, 1);
    REQUIRE(p.Levels() == 2);  // 300×200, then 150×100 (≤ 256 a side)
    REQUIRE(p.FinestKept() == 1);
    const Vec3 l = Normalize(Vec3(0.5, -0.2, 0.8)), raking = Normalize(Vec3(0.9, 0.1, 0.2));

    // Before Load: the preview at the default light, "loading" for anything else.
    p.LoadPreview();
    const ViewPixels pre = p.Render(View(0, 0, 2, 150, 100, p.Header().default_light));
    CHECK(pre.level == -1);
    CHECK_THROWS_WITH(p.Render(View(0, 0, 2, 150, 100, l)), Catch::Matchers::Contains("loading"));
    p.Load();
    REQUIRE(p.Loaded());

    for (const RelightMode m : {RelightMode::Relit, RelightMode::Normal, RelightMode::Specular}) {
        for (const Vec3 light : {l, raking}) {
            // Level 0, read on demand: a 120×80 window at (100, 60) is relight's image there.
            Image full = RelightFile(*OpenRelightable(path), light, m);
            std::vector<uint8_t> want(full.pixels.size() / 3 * 4);
            EncodeForDisplay8(p.Header(), m, full.pixels.data(), full.pixels.size() / 3, want.data());
            const ViewPixels v = p.Render(View(100, 60, 1, 120, 80, light, m));
            REQUIRE(v.level == 0);
            size_t differ = 0;
            for (int y = 0; y < 80; ++y)
                for (int x = 0; x < 120; ++x)
                    for (int c = 0; c < 3; ++c)
                        differ += v.rgba[(size_t(y) * 120 + x) * 4 + c] != want[(size_t(y + 60) * 300 + x + 100) * 4 + c];
            CHECK(differ == 0);
        }
    }

    // Level 1: the relight of the 2×2-averaged model (normals renormalised), gathered at 1:2.
    {
        RexrBand all;
        auto reader = OpenRelightable(path);
        reader->ReadBand(0, 200, all, kPartCoefficients | kPartNormal | kPartAlbedo);
        RexrBand half;
        half.Resize(0, 100, 150, all.terms, 0, kPartCoefficients | kPartNormal | kPartAlbedo);
        auto avg = [&](const std::vector<float>& src, std::vector<float>& dst, int planes) {
            for (int c = 0; c < planes; ++c)
                for (int y = 0; y < 100; ++y)
                    for (int x = 0; x < 150; ++x) {
                        float s = 0;
                        for (int dy = 0; dy < 2; ++dy)
                            for (int dx = 0; dx < 2; ++dx)
                                s += src[size_t(c) * 60000 + size_t(2 * y + dy) * 300 + 2 * x + dx];
                        dst[size_t(c) * 15000 + size_t(y) * 150 + x] = s / 4.0f;
                    }
        };
        avg(all.coeff, half.coeff, all.terms * 3);
        avg(all.normal, half.normal, 3);
        avg(all.albedo, half.albedo, 3);
        for (size_t i = 0; i < 15000; ++i) {
            const double n = std::sqrt(double(half.normal[i]) * half.normal[i] + double(half.normal[15000 + i]) * half.normal[15000 + i] +
                                       double(half.normal[30000 + i]) * half.normal[30000 + i]);
            for (int a = 0; a < 3; ++a)
                half.normal[size_t(a) * 15000 + i] = float(half.normal[size_t(a) * 15000 + i] / n);
        }
        std::vector<float> rgb(15000 * 3);
        RelightBand(p.Header(), half, raking, RelightMode::Relit, 1.0, rgb.data());
        std::vector<uint8_t> want(15000 * 4);
        EncodeForDisplay8(p.Header(), RelightMode::Relit, rgb.data(), 15000, want.data());
        const ViewPixels v = p.Render(View(0, 0, 2, 150, 100, raking));
        REQUIRE(v.level == 1);
        int worst = 0;
        for (size_t i = 0; i < 15000; ++i)
            for (int c = 0; c < 3; ++c)
                worst = std::max(worst, std::abs(int(v.rgba[i * 4 + c]) - int(want[i * 4 + c])));
        CHECK(worst <= 1);  // the same sums in another order
    }

    // Off the image: alpha 0. Bad views and a removed file: said.
    const ViewPixels off = p.Render(View(-50, -50, 1, 60, 60, l));
    CHECK(off.rgba[3] == 0);
    CHECK(off.rgba[(size_t(59) * 60 + 59) * 4 + 3] == 255);
    CHECK_THROWS_WITH(p.Render(View(0, 0, 1, 9000, 10, l)), Catch::Matchers::Contains("outside 1-8192"));
    CHECK_THROWS_WITH(p.Render(View(0, 0, 0, 10, 10, l)), Catch::Matchers::Contains("invalid position or scale"));
    std::filesystem::remove_all(dir);
    CHECK_THROWS_WITH(p.Render(View(0, 0, 1, 10, 10, l)), Catch::Matchers::Contains("disappeared"));
}
