// SPDX-License-Identifier: MIT
// The viewer's pyramid without a browser: a full-resolution view read on demand gives relight's
// codes exactly, a coarser level is the relight of the 2×2-averaged model, a large file's overview
// is relit in every mode while the model loads (a small file's views wait), bad views are
// refused, a removed file is said. The scholar's tools' core: annotation pages checked, the height
// profile along a line, a stored scale, the IIIF tiles and manifest.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "screenlit/annotations.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/publish.h"
#include "screenlit/staged_output.h"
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

namespace {

// A page of `items` annotations as the viewer writes it (docs/viewer.md).
std::string Page(const std::string& items, const std::string& extra = "") {
    return "{\"@context\": \"http://www.w3.org/ns/anno.jsonld\", \"id\": \"urn:uuid:1\", \"type\": \"AnnotationPage\"" +
           extra + ", \"items\": [" + items + "]}";
}
std::string Note(const std::string& svg, const std::string& motivation = "commenting", const std::string& more = "") {
    return "{\"id\": \"urn:uuid:a\", \"type\": \"Annotation\", \"motivation\": \"" + motivation +
           "\", \"body\": {\"type\": \"TextualBody\", \"value\": \"a crack\"}, \"target\": {\"type\": \"SpecificResource\", "
           "\"source\": \"v.rexr\", \"selector\": {\"type\": \"SvgSelector\", \"value\": \"" + svg + "\"}}" + more + "}";
}
const std::string kLine = "<svg xmlns='http://www.w3.org/2000/svg'><polyline points='10,20 110.5,20'/></svg>";

}  // namespace

TEST_CASE("view: annotation pages are checked before they are kept, and a IIIF canvas gets their shapes", "[view][annotate]") {
    const std::string good = Page(Note(kLine) + "," +
                                      Note("<svg><circle cx='5' cy='6' r='4'/></svg>", "describing",
                                           ", \"screenlit:measure\": \"distance\", \"screenlit:view\": {\"light\": [0, 0, 1]}"),
                                  ", \"screenlit:pixelSizeMm\": 0.05");
    const AnnotationSummary s = CheckAnnotations(good, "page");
    CHECK(s.annotations == 2);
    CHECK(s.measures == 1);
    CHECK(s.pixel_mm == Approx(0.05));
    CHECK(CheckAnnotations(Page(""), "page").annotations == 0);

    // Each problem is one error naming the page and what is wrong.
    const std::pair<std::string, const char*> bad[] = {
        {"not json", "page"},
        {"{\"type\": \"Annotation\"}", "not \"AnnotationPage\""},
        {Page(Note(kLine, "liking")), "motivation \"liking\""},
        {Page(Note("<svg><polyline points='1,2 1e400,3'/></svg>")), "not a finite number"},
        {Page(Note("<svg><polyline points='1,2 3e7,3'/></svg>")), "within 1e7 px"},
        {Page(Note("<polyline points='1,2'/>")), "not an <svg>"},
        {Page(Note("<svg></svg>")), "no points"},
        {Page(Note(kLine, "describing", ", \"screenlit:measure\": \"volume\"")), "\"volume\""},
        {Page(Note(kLine, "commenting", ", \"screenlit:view\": {\"light\": [0, 7, 1]}")), "light"},
        {Page("", ", \"screenlit:pixelSizeMm\": -1"), "pixelSizeMm"},
    };
    for (const auto& [text, want] : bad) {
        INFO(text);
        CHECK_THROWS_WITH(CheckAnnotations(text, "page"),
                          Catch::Matchers::StartsWith("page") && Catch::Matchers::Contains(want));
    }
    std::string many;
    for (int i = 0; i < 10001; ++i)
        many += (i ? "," : "") + Note(kLine);
    CHECK_THROWS_WITH(CheckAnnotations(Page(many), "page"), Catch::Matchers::Contains("more than 10000"));

    // Beside the file, written whole; a folder's page is beside the folder.
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "screenlit-test-annotate";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    const std::string file = (dir / "v.rexr").string();
    CHECK(AnnotationsPathFor(file) == file + ".annotations.json");
    CHECK(AnnotationsPathFor((dir / "web").string() + "/") == (dir / "web").string() + ".annotations.json");
    CHECK(ReadAnnotations(file).empty());
    CHECK_THROWS_WITH(WriteAnnotations(file, Page(Note(kLine, "liking"))), Catch::Matchers::Contains("liking"));
    CHECK_FALSE(std::filesystem::exists(AnnotationsPathFor(file)));  // nothing written
    WriteAnnotations(file, good);
    CHECK(ReadAnnotations(file) == good);
    // Someone's file that is not a page is never written over.
    WriteTextFile(AnnotationsPathFor(file), "my notes, not JSON");
    CHECK_THROWS_WITH(ReadAnnotations(file), Catch::Matchers::StartsWith(AnnotationsPathFor(file)));
    CHECK_THROWS_WITH(WriteAnnotations(file, good), Catch::Matchers::Contains("left as it is"));
    {
        const auto b = ReadFileBytes(AnnotationsPathFor(file), 100);
        CHECK(std::string(b.begin(), b.end()) == "my notes, not JSON");
    }

    // On a IIIF canvas: the same selectors, targets on the canvas, ids under the page, no screenlit:*.
    const nlohmann::json c = nlohmann::json::parse(AnnotationsForCanvas(good, "https://m/c/1/a", "https://m/c/1"));
    REQUIRE(c["items"].size() == 2);
    CHECK(c["type"] == "AnnotationPage");
    CHECK(c["items"][1]["id"] == "https://m/c/1/a/a2");
    CHECK(c["items"][0]["target"]["source"] == "https://m/c/1");
    CHECK(c["items"][0]["target"]["selector"]["value"] == kLine);
    CHECK(c["items"][1]["motivation"] == "commenting");
    CHECK_FALSE(c["items"][1].contains("screenlit:measure"));
    std::filesystem::remove_all(dir);
}

TEST_CASE("view: the height profile is the stored height along the line, and a stored scale keeps the model", "[view][annotate]") {
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "screenlit-test-profile";
    std::filesystem::remove_all(dir);
    const std::string plain = WriteFile(dir), path = (dir / "h.rexr").string();
    // A plane z = 0.5 x + 0.25 y (pixel indices): bilinear sampling is exact on it.
    CopyRexr(
        plain, path,
        [](RexrHeader& h) {
            h.has_height = true;
            h.height_units = "px";
        },
        [](RexrBand& b) {
            b.height.resize(b.Pixels());
            for (int y = 0; y < b.rows; ++y)
                for (int x = 0; x < b.width; ++x)
                    b.height[size_t(y) * b.width + x] = float(0.5 * x + 0.25 * (b.y0 + y));
        },
        false);
    ViewPyramid p(OpenRelightable(path), path, 1);
    p.Load();
    // Centres at +0.5: from pixel (10, 20) to (110, 70), 11 samples 10 px and 5 px apart.
    const std::vector<float> z = p.HeightProfile(10.5, 20.5, 110.5, 70.5, 11);
    REQUIRE(z.size() == 11);
    for (int i = 0; i < 11; ++i)
        CHECK(z[size_t(i)] == Approx(0.5 * (10 + 10 * i) + 0.25 * (20 + 5 * i)).epsilon(2e-3));  // stored as half
    // Between pixels: the bilinear mean; beyond the image: its edge.
    CHECK(p.HeightProfile(11, 21, 11, 21, 2)[0] == Approx(0.5 * 10.5 + 0.25 * 20.5).epsilon(2e-3));
    CHECK(p.HeightProfile(-50, 21, -50, 21, 2)[0] == Approx(0.25 * 20.5).epsilon(2e-3));
    CHECK_THROWS_WITH(p.HeightProfile(0, 0, 1, 1, 1), Catch::Matchers::Contains("samples"));
    CHECK_THROWS_WITH(p.HeightProfile(0, 0, 1e9, 1, 2), Catch::Matchers::Contains("1e7"));
    {
        ViewPyramid q(OpenRelightable(plain), plain, 1);
        q.Load();
        CHECK_THROWS_WITH(q.HeightProfile(0, 0, 1, 1, 2), Catch::Matchers::Contains("no height layer"));
    }

    // The scale stored into the file in place: the same pixels after, read from the new file.
    const Vec3 l = Normalize(Vec3(0.3, 0.2, 0.9));
    const ViewPixels before = p.Render(View(0, 0, 1, 300, 200, l));
    CopyRexr(path, path, [](RexrHeader& h) { h.pixel_mm = 0.0421; }, {}, true);
    CHECK_THROWS_WITH(p.Render(View(0, 0, 1, 300, 200, l)), Catch::Matchers::Contains("changed"));
    p.Reopen(OpenRelightable(path));
    CHECK(p.Header().pixel_mm == Approx(0.0421));
    CHECK(p.Render(View(0, 0, 1, 300, 200, l)).rgba == before.rgba);
    CHECK(DifferFromRelight(path, before, 0, 0, l, RelightMode::Relit) == 0);
    CHECK(p.HeightProfile(10.5, 20.5, 110.5, 70.5, 11) == z);
    CHECK(RemoveStaleTemporaries(path) == 0);
    std::filesystem::remove_all(dir);
}

TEST_CASE("publish: IIIF level-0 tiles cover every scale factor and hold the relit preview", "[view][iiif]") {
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "screenlit-test-iiif";
    std::filesystem::remove_all(dir);
    const std::string path = WriteFile(dir);
    const std::string site = (dir / "site").string();
    std::filesystem::create_directories(site);
    auto reader = OpenRelightable(path);
    IiifOptions o;
    o.base_url = "https://museum.example/v";
    o.tile = 64;
    for (const char* bad : {"museum/v", "ftp://m/v", "https://", "https:///v", "https://m/v?x=1", "https://m/a b"})
        CHECK_THROWS_WITH(PublishIiif(*reader, "v.rexr", site, IiifOptions{bad, 64}, ""),
                          Catch::Matchers::Contains("absolute URL"));
    CheckIiifBaseUrl("http://127.0.0.1:8000/coin/");
    const IiifSummary s = PublishIiif(*reader, "v.rexr", site, o, Page(Note(kLine)));
    CHECK(s.images == 3);
    // 300×200 in 64-px tiles: scale factors 1, 2, 4, 8 (the last level, 38×25, one tile);
    // 20 + 6 + 2 + 1 tiles, the whole image's also under "full" (which is also its size's file),
    // the three other levels' sizes and max; an info.json each, and the manifest. Each file once,
    // and the summary counts what is on disk.
    const int tiles = 20 + 6 + 2 + 1;
    CHECK(s.files == 3 * (tiles + 1 + 3 + 1 + 1) + 1);
    size_t on_disk = 0;
    for (const auto& e : std::filesystem::recursive_directory_iterator(site))
        on_disk += e.is_regular_file();
    CHECK(on_disk == s.files);
    const Image relit = RelightFile(*reader, reader->Header().default_light, RelightMode::Relit);
    Image want = relit;
    EncodeForDisplay(reader->Header(), RelightMode::Relit, want.pixels.data(), want.pixels.size());
    for (const char* layer : {"preview", "albedo", "normal"}) {
        const std::filesystem::path svc = std::filesystem::path(site) / "iiif" / layer;
        const nlohmann::json info = nlohmann::json::parse(std::string(
            [&] { auto b = ReadFileBytes((svc / "info.json").string(), 1 << 20); return std::string(b.begin(), b.end()); }()));
        CHECK(info["id"] == std::string("https://museum.example/v/iiif/") + layer);
        CHECK(info["type"] == "ImageService3");
        CHECK(info["profile"] == "level0");
        CHECK(info["width"] == 300);
        CHECK(info["height"] == 200);
        CHECK(info["tiles"][0]["scaleFactors"] == nlohmann::json::array({1, 2, 4, 8}));
        // Every tile a client computes from info.json (the Image API's tile rule) is there, at its size.
        for (int sf : {1, 2, 4, 8})
            for (int y = 0; y < 200; y += 64 * sf)
                for (int x = 0; x < 300; x += 64 * sf) {
                    const int rw = std::min(64 * sf, 300 - x), rh = std::min(64 * sf, 200 - y);
                    const int sw = (rw + sf - 1) / sf, sh = (rh + sf - 1) / sf;
                    const std::string t = std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(rw) + "," +
                                          std::to_string(rh) + "/" + std::to_string(sw) + "," + std::to_string(sh) +
                                          "/0/default.jpg";
                    INFO(layer << " " << t);
                    const Image img = ReadImage((svc / t).string());
                    CHECK(img.width == sw);
                    CHECK(img.height == sh);
                }
        for (const nlohmann::json& z : info["sizes"])
            CHECK(std::filesystem::exists(svc / "full" /
                                          (std::to_string(int(z["width"])) + "," + std::to_string(int(z["height"]))) / "0" /
                                          "default.jpg"));
        CHECK(std::filesystem::exists(svc / "full/max/0/default.jpg"));
    }
    // A full-resolution tile is the relit preview at those pixels, to JPEG's loss.
    const Image t = ReadImage((std::filesystem::path(site) / "iiif/preview/128,64,64,64/64,64/0/default.jpg").string());
    double sum = 0, worst = 0;
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 64; ++x)
            for (int c = 0; c < 3; ++c) {
                const double d = std::fabs(t.at(x, y, c) - std::clamp(want.at(128 + x, 64 + y, c), 0.0f, 1.0f)) * 255;
                sum += d;
                worst = std::max(worst, d);
            }
    // JPEG at quality 95, 4:4:4: its quantiser steps are 1-3 codes per DCT coefficient (this tile
    // measured a mean of 0.80 and a worst of 7.5 codes; at quality 100, 0.3 and 3).
    CHECK(sum / (64 * 64 * 3) < 1.2);
    CHECK(worst < 12);
    // The manifest: one canvas painted with the three, the annotations on it, the model in seeAlso.
    const auto mb = ReadFileBytes((std::filesystem::path(site) / "manifest.json").string(), 1 << 20);
    const nlohmann::json m = nlohmann::json::parse(std::string(mb.begin(), mb.end()));
    CHECK(m["id"] == "https://museum.example/v/manifest.json");
    const nlohmann::json& canvas = m["items"][0];
    CHECK(canvas["width"] == 300);
    CHECK(canvas["items"][0]["items"][0]["body"]["items"].size() == 3);
    CHECK(canvas["items"][0]["items"][0]["target"] == canvas["id"]);
    CHECK(canvas["annotations"][0]["items"][0]["target"]["source"] == canvas["id"]);
    CHECK(m["seeAlso"][0]["id"] == "https://museum.example/v/model.json");
    CHECK(m["seeAlso"][0]["profile"] == kIiifModelProfile);
    std::filesystem::remove_all(dir);
}
