// SPDX-License-Identifier: MIT
// A fit in tiles (plan, tile parts, assembly) against the single fit, byte for byte; the batch's
// file logic (captures named, inputs' fingerprint, records).
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "screenlit/batch.h"
#include "screenlit/error.h"
#include "screenlit/fit.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/capture_plan.h"
#include "screenlit/rexr.h"
#include "screenlit/simulator.h"
#include "test_util.h"

using namespace screenlit;

namespace {

std::string Bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void Simulate(const std::string& dir, int w, int h, SceneKind scene) {
    CaptureConfig cfg = LoadCaptureConfig(test::SampleConfig("single_monitor.json"));
    cfg.camera.width_px = w;
    cfg.camera.height_px = h;
    const CapturePlan plan = MakePlan(cfg, "exr");
    SimulateOptions so;
    so.noise_sigma = 0.002;
    Simulator sim(plan, scene, Material{MaterialKind::Glossy}, so);
    std::filesystem::create_directories(dir + "/images");
    for (size_t i = 0; i < plan.shots.size(); ++i)
        WriteImage(dir + "/" + plan.shots[i].file, sim.RenderShot(i), PixelType::Float);
    WriteImage(dir + "/" + plan.black_file, sim.RenderBlack(), PixelType::Float);
    WritePlanFiles(plan, dir, false);
}

std::vector<std::string> FitInTiles(const LightSet& set, const FitOptions& fo, const std::string& dir, int tiles,
                                    const std::string& out) {
    const std::string plan = dir + "/plan.json";
    std::filesystem::remove(plan);
    const int H = FitPlanStage(set, fo, out, plan);
    std::vector<std::string> parts;
    const auto rows = TileRows(H, tiles);
    for (size_t i = rows.size(); i-- > 0;) {  // in any order
        parts.insert(parts.begin(), dir + "/tile-" + std::to_string(i) + ".part");
        CHECK(FitTileStage(set, fo, plan, int(i), tiles, parts.front()));
    }
    FitAssembleStage(plan, parts, out, true);
    return parts;
}

}  // namespace

TEST_CASE("Tile rows: on 16-row boundaries, covering the image once", "[batch][tiles]") {
    for (int H : {1, 15, 16, 70, 1000, 4592})
        for (int n : {1, 2, 3, 4, 7, 64}) {
            const auto r = TileRows(H, n);
            REQUIRE(!r.empty());
            CHECK(int(r.size()) == std::min(n, (H + 15) / 16));
            CHECK(r.front().first == 0);
            CHECK(r.back().second == H);
            for (size_t i = 0; i < r.size(); ++i) {
                CHECK(r[i].second > r[i].first);
                if (i > 0)
                    CHECK(r[i].first == r[i - 1].second);
                if (i + 1 < r.size())
                    CHECK(r[i].second % 16 == 0);
            }
        }
    CHECK_THROWS_AS(TileRows(100, 0), Error);
}

TEST_CASE("A fit in tiles is byte-equal to the single fit (near and far field, both layouts, many bands)",
          "[batch][tiles][fit]") {
    test::ScratchDir dir;
    Simulate(dir.Path(), 300, 40, SceneKind::Sphere);  // wider than a far-field span; 3 tiles of 16, 16, 8 rows
    struct Case {
        const char* manifest;
        const char* layout;
        size_t band_bytes;  // 1: the minimum, 16-row bands (a band per tile and more); else one band
    };
    for (const Case& c : {Case{"capture.json", "compact", 1}, Case{"capture.json", "compact", size_t(64) << 20},
                          Case{"capture.json", "full", 1}, Case{"lights.lp", "compact", 1}, Case{"lights.lp", "full", 1}}) {
        INFO(c.manifest << ", " << c.layout << ", band budget " << c.band_bytes);
        const LightSet set = ReadLightSet(dir / c.manifest);
        FitOptions fo;
        fo.layout = c.layout;
        fo.band_bytes = c.band_bytes;
        fo.force = true;
        const FitReport one = FitCapture(set, fo, dir / "one.rexr");
        const std::vector<std::string> parts = FitInTiles(set, fo, dir.Path(), 3, dir / "tiled.rexr");
        CHECK(parts.size() == 3);
        CHECK(Bytes(dir / "one.rexr") == Bytes(dir / "tiled.rexr"));
        CHECK(RexrReader(dir / "tiled.rexr").Header().fit_rmse == Approx(one.rmse).epsilon(1e-6));
        // A rerun of a tile that is there does nothing; the assembly refuses a gap, a part of
        // another plan and a truncated part, and writes nothing.
        CHECK_FALSE(FitTileStage(set, fo, dir / "plan.json", 1, 3, parts[1]));
        std::filesystem::remove(dir / "bad.rexr");
        CHECK_THROWS_WITH(FitAssembleStage(dir / "plan.json", {parts[0], parts[2]}, dir / "bad.rexr", false),
                          Catch::Contains("do not cover rows"));
        CHECK_FALSE(std::filesystem::exists(dir / "bad.rexr"));
        std::filesystem::resize_file(parts[1], std::filesystem::file_size(parts[1]) - 7);
        CHECK_THROWS_WITH(FitAssembleStage(dir / "plan.json", parts, dir / "bad.rexr", false),
                          Catch::Contains("truncated"));
        CHECK_FALSE(std::filesystem::exists(dir / "bad.rexr"));
        FitOptions other = fo;
        other.order = 1;
        CHECK_THROWS_WITH(FitTileStage(set, other, dir / "plan.json", 1, 3, parts[1]),
                          Catch::Contains("made for another capture or other options"));
    }
}

TEST_CASE("A damaged plan is refused before it sizes anything", "[batch][tiles][errors]") {
    test::ScratchDir dir;
    Simulate(dir.Path(), 64, 32, SceneKind::Relief);
    const LightSet set = ReadLightSet(dir / "lights.lp");
    FitOptions fo;
    FitPlanStage(set, fo, dir / "x.rexr", dir / "plan.json");
    const std::string text = Bytes(dir / "plan.json");
    auto tamper = [&](const std::string& from, const std::string& to) {
        std::string t = text;
        const size_t at = t.find(from);
        REQUIRE(at != std::string::npos);
        t.replace(at, from.size(), to);
        std::ofstream(dir / "bad.json") << t;
        return dir / "bad.json";
    };
    CHECK_THROWS_WITH(FitAssembleStage(tamper("\"width\": 64", "\"width\": 1000000000"), {}, dir / "y.rexr", false),
                      Catch::Contains("width"));
    CHECK_THROWS_WITH(FitAssembleStage(tamper("\"components\": ", "\"components\": 9999"), {}, dir / "y.rexr", false),
                      Catch::Contains("components"));
    CHECK_THROWS_WITH(FitAssembleStage(tamper("\"screenlit_fit_plan\": 6", "\"screenlit_fit_plan\": 7"), {}, dir / "y.rexr", false),
                      Catch::Contains("not a screenlit fit plan"));
    CHECK_FALSE(std::filesystem::exists(dir / "y.rexr"));
}

TEST_CASE("Batch captures: files, folders, lists, one name each", "[batch]") {
    test::ScratchDir dir;
    namespace fs = std::filesystem;
    fs::create_directories(dir / "a");
    fs::create_directories(dir / "b");
    fs::create_directories(dir / "c");
    std::ofstream(dir / "a/capture.json") << "{}";
    std::ofstream(dir / "b/shoot.lp") << "0\n";
    std::ofstream(dir / "c/one.lp") << "0\n";
    std::ofstream(dir / "c/two.lp") << "0\n";
    std::ofstream(dir / "list.txt") << "# two captures\na\n\n  b/shoot.lp  \n";
    const auto caps = ResolveCaptures({"@" + (dir / "list.txt"), dir / "c/one.lp"});
    REQUIRE(caps.size() == 3);
    CHECK(caps[0].name == "a");
    CHECK(caps[0].manifest == fs::path(dir / "a/capture.json").lexically_normal().string());
    CHECK(caps[1].name == "shoot");
    CHECK(caps[2].name == "one");
    CHECK_THROWS_WITH(ResolveCaptures({"@" + (dir / "list.txt"), dir / "a/capture.json"}), Catch::Contains("listed twice"));
    CHECK_THROWS_WITH(ResolveCaptures({dir / "c"}), Catch::Contains("2 .lp files and no capture.json"));
    CHECK_THROWS_WITH(ResolveCaptures({dir / "nope"}), Catch::Contains("no such capture"));
    fs::create_directories(dir / "d/a");
    std::ofstream(dir / "d/a/capture.json") << "{}";
    CHECK_THROWS_WITH(ResolveCaptures({dir / "a", dir / "d/a"}), Catch::Contains("has the name 'a'"));
}

TEST_CASE("Inputs' fingerprint follows the photos' bytes, records round-trip", "[batch]") {
    test::ScratchDir dir;
    Simulate(dir.Path(), 32, 16, SceneKind::Relief);
    const LightSet set = ReadLightSet(dir / "lights.lp");
    const std::string h0 = InputsHash(set);
    CHECK(h0.size() == 16);
    const std::string photo = set.Resolve(set.lights[3].file);
    const std::string bytes = Bytes(photo);
    std::filesystem::last_write_time(photo, std::filesystem::file_time_type::clock::now());
    CHECK(InputsHash(set) == h0);  // touched, not changed
    std::string changed = bytes;
    changed[changed.size() / 2] ^= 1;
    std::ofstream(photo, std::ios::binary) << changed;
    CHECK(InputsHash(set) != h0);
    std::ofstream(photo, std::ios::binary) << bytes;
    CHECK(InputsHash(set) == h0);

    BatchRecord r;
    r.name = "coin";
    r.status = "done";
    r.inputs_hash = h0;
    r.wall_s = 1.5;
    r.bytes = 123456789012ull;
    r.fit_rmse = 0.75;
    WriteBatchRecord(dir / "coin.json", r);
    BatchRecord back;
    REQUIRE(ReadBatchRecord(dir / "coin.json", back));
    CHECK(back.status == "done");
    CHECK(back.inputs_hash == h0);
    CHECK(back.bytes == r.bytes);
    CHECK(back.fit_rmse == 0.75);
    CHECK_FALSE(ReadBatchRecord(dir / "none.json", back));
    std::ofstream(dir / "bad.json") << R"({"screenlitBatchRecord": 1, "name": "x", "input": "", "output": "", "status": "lost"})";
    CHECK_THROWS_WITH(ReadBatchRecord(dir / "bad.json", back), Catch::Contains("expected running, done or failed"));
}
