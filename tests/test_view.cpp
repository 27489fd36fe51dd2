// SPDX-License-Identifier: MIT
// The viewer's pyramid without a browser: a full-resolution view read on demand gives relight's
// codes exactly, a coarser level is the relight of the 2×2-averaged model, a large file's overview
// is relit in every mode while the model loads (a small file's views wait), bad views are
// refused, a removed file is said.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "screenlit/error.h"
#include "screenlit/render.h"
#include "screenlit/rti_formats.h"
#include "screenlit/view_pyramid.h"
#include "smooth_rexr.h"

using namespace screenlit;

namespace {

// A 300×200 order-2 file (smooth_rexr.h).
std::string WriteFile(const std::filesystem::path& dir) {
    std::filesystem::create_directories(dir);
    const std::string path = (dir / "v.rexr").string();
    WriteSmoothRexr(path, 300, 200, 2);
    return path;
}

// How many codes of a 1:1 view from image pixel (x0, y0) differ from `relight`'s whole image
// (the same light and mode) at those pixels.
size_t DifferFromRelight(const std::string& path, const ViewPixels& v, int x0, int y0, Vec3 light, RelightMode m) {
    auto reader = OpenRelightable(path);
    const int W = reader->Header().width;
    Image full = RelightFile(*reader, light, m);
    std::vector<uint8_t> want(full.pixels.size() / 3 * 4);
    EncodeForDisplay8(reader->Header(), m, full.pixels.data(), full.pixels.size() / 3, want.data());
    size_t differ = 0;
    for (int y = 0; y < v.height; ++y)
        for (int x = 0; x < v.width; ++x)
            for (int c = 0; c < 3; ++c)
                differ += v.rgba[(size_t(y) * v.width + x) * 4 + c] != want[(size_t(y + y0) * W + x + x0) * 4 + c];
    return differ;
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

    // Before Load: a file this small has no overview, so every view is "loading".
    p.LoadOverview();
    CHECK_THROWS_WITH(p.Render(View(0, 0, 2, 150, 100, p.Header().default_light)), Catch::Matchers::Contains("loading"));
    CHECK_THROWS_WITH(p.Render(View(0, 0, 2, 150, 100, l, RelightMode::Specular)), Catch::Matchers::Contains("loading"));
    p.Load();
    REQUIRE(p.Loaded());

    for (const RelightMode m : {RelightMode::Relit, RelightMode::Normal, RelightMode::Specular}) {
        for (const Vec3 light : {l, raking}) {
            // Level 0, read on demand: a 120×80 window at (100, 60) is relight's image there.
            const ViewPixels v = p.Render(View(100, 60, 1, 120, 80, light, m));
            REQUIRE(v.level == 0);
            CHECK(DifferFromRelight(path, v, 100, 60, light, m) == 0);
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

    // A level read from the file only up to √2 of its pixels per window pixel: 1:1.3 reads level 0,
    // 1:1.6 is drawn from level 1 (in memory) rather than a region of 2.6 times the window's pixels.
    CHECK(p.Render(View(0, 0, 1.3, 100, 80, l)).level == 0);
    CHECK(p.Render(View(0, 0, 1.6, 100, 80, l)).level == 1);

    // Off the image: alpha 0. Bad views and a removed file: said.
    const ViewPixels off = p.Render(View(-50, -50, 1, 60, 60, l));
    CHECK(off.rgba[3] == 0);
    CHECK(off.rgba[(size_t(59) * 60 + 59) * 4 + 3] == 255);
    CHECK_THROWS_WITH(p.Render(View(0, 0, 1, 9000, 10, l)), Catch::Matchers::Contains("outside 1-8192"));
    CHECK_THROWS_WITH(p.Render(View(0, 0, 0, 10, 10, l)), Catch::Matchers::Contains("invalid position or scale"));
    std::filesystem::remove_all(dir);
    CHECK_THROWS_WITH(p.Render(View(0, 0, 1, 10, 10, l)), Catch::Matchers::Contains("disappeared"));
}

TEST_CASE("view: while the model loads, a large file's overview is relit in every mode", "[view][overview]") {
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "screenlit-test-view-overview";
    std::filesystem::create_directories(dir);
    const std::string path = (dir / "wide.rexr").string();
    WriteSmoothRexr(path, 1400, 96, 2);  // overview level 2: 350 × 24
    ViewPyramid p(OpenRelightable(path), path, 64u << 20);
    const RexrHeader& h = p.Header();
    REQUIRE(h.overview_level == 2);
    const Vec3 l = Normalize(Vec3(0.6, -0.3, 0.5));
    CHECK_THROWS_WITH(p.Render(View(0, 0, 4, 350, 24, l)), Catch::Matchers::Contains("loading"));
    p.LoadOverview();
    // The overview as the file holds it, relit by RelightRegion: the view at 1:4 is those codes.
    RexrBand ov;
    OpenRelightable(path)->ReadOverview(ov, kPartCoefficients | kPartNormal | kPartAlbedo);
    REQUIRE(ov.width == 350);
    for (const RelightMode m : {RelightMode::Relit, RelightMode::Normal, RelightMode::Specular, RelightMode::MultiLight}) {
        INFO(RelightModeName(m));
        std::vector<float> rgb(ov.Pixels() * 3);
        RelightRegion(h, ov, l, m, ModeParams(), 1.0, rgb.data());
        std::vector<uint8_t> want(ov.Pixels() * 4);
        EncodeForDisplay8(h, m, rgb.data(), ov.Pixels(), want.data());
        const ViewPixels v = p.Render(View(0, 0, 4, 350, 24, l, m));
        CHECK(v.provisional);
        CHECK(v.level == 2);
        CHECK(v.rgba == want);
    }
    // Zoomed in to 1:1 the overview is all there is until the load; then level 0, exact.
    const ViewPixels zoomed = p.Render(View(100, 10, 1, 200, 40, l));
    CHECK(zoomed.provisional);
    CHECK(zoomed.level == 2);
    p.Load();
    const ViewPixels sharp = p.Render(View(100, 10, 1, 200, 40, l));
    CHECK_FALSE(sharp.provisional);
    CHECK(sharp.level == 0);
    CHECK(DifferFromRelight(path, sharp, 100, 10, l, RelightMode::Relit) == 0);
    std::filesystem::remove_all(dir);
}
