// SPDX-License-Identifier: MIT
// Outputs appear whole or not at all; inputs are never overwritten.
#include <catch2/catch.hpp>

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "screenlit/error.h"
#include "screenlit/staged_output.h"
#include "test_util.h"

using namespace screenlit;
namespace fs = std::filesystem;

TEST_CASE("A staged folder appears only on commit and vanishes on failure", "[staged]") {
    test::ScratchDir d;
    {
        StagedDir s(d / "out", false);
        std::ofstream(s.Path() + "/a.txt") << "x";
        CHECK(!fs::exists(d / "out"));
        // no commit: as if an error were thrown here
    }
    CHECK(!fs::exists(d / "out"));
    CHECK(fs::is_empty(d.Path()));
    {
        StagedDir s(d / "out", false);
        std::ofstream(s.Path() + "/a.txt") << "x";
        s.Commit();
    }
    CHECK(fs::exists(d / "out/a.txt"));
    CHECK_THROWS_WITH(StagedDir(d / "out", false), Catch::EndsWith("out: already exists (use --force to replace it)"));
    {
        StagedDir s(d / "out", true);
        std::ofstream(s.Path() + "/b.txt") << "y";
        s.Commit();
    }
    CHECK(!fs::exists(d / "out/a.txt"));
    CHECK(fs::exists(d / "out/b.txt"));
    CHECK(std::distance(fs::directory_iterator(d.Path()), fs::directory_iterator()) == 1);
}

TEST_CASE("A staged file keeps its extension and is renamed on commit", "[staged]") {
    test::ScratchDir d;
    {
        StagedFile f(d / "img.exr", false);
        CHECK(fs::path(f.Path()).extension() == ".exr");
        std::ofstream(f.Path()) << "data";
    }
    CHECK(fs::is_empty(d.Path()));
    CHECK_THROWS_WITH(StagedFile(d / "nodir/img.exr", false), Catch::Contains("does not exist"));
}

TEST_CASE("Unwritable output folders and inputs as outputs are refused", "[staged][errors]") {
    test::ScratchDir d;
    fs::create_directories(d / "ro");
    ::chmod((d / "ro").c_str(), 0555);
    if (::geteuid() != 0) {  // root may write anywhere
        CHECK_THROWS_WITH(StagedDir(d / "ro/out", false), Catch::Contains("cannot create output folder"));
        CHECK_THROWS_WITH(StagedFile(d / "ro/x.exr", false), Catch::Contains("not writable"));
    } else {
        WARN("running as root: the read-only folder checks are skipped");
    }
    ::chmod((d / "ro").c_str(), 0755);
    std::ofstream(d / "in.json") << "{}";
    CHECK_THROWS_WITH(RefuseToOverwriteInput(d / "in.json", {d / "in.json"}), Catch::Contains("refusing to overwrite"));
    CHECK_THROWS_WITH(RefuseToOverwriteInput(d.Path(), {d / "in.json"}), Catch::Contains("refusing to overwrite"));
    CHECK_NOTHROW(RefuseToOverwriteInput(d / "other", {d / "in.json"}));
}
