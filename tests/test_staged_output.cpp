// SPDX-License-Identifier: MIT
// Outputs appear whole or not at all; inputs are never overwritten.
#include <catch2/catch.hpp>

#include <sys/stat.h>
#include <sys/wait.h>

#include <csignal>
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

namespace {

// A PID that has just exited (forked and reaped): no process has it.
pid_t DeadPid() {
    const pid_t p = ::fork();
    if (p == 0)
        ::_exit(0);
    int st = 0;
    ::waitpid(p, &st, 0);
    return p;
}

}  // namespace

TEST_CASE("Temporaries of killed runs are removed by the next run, a live run's kept", "[staged][faults]") {
    test::ScratchDir d;
    const std::string dead = std::to_string(DeadPid()), live = std::to_string(::getppid());
    std::ofstream(d / ("." + std::string("out.tmp-") + dead + "-0badf00d.rexr")) << "half a file";
    std::ofstream(d / ("." + std::string("out.tmp-") + live + "-0badf00d.rexr")) << "another run, still going";
    std::ofstream(d / ".other.tmp-1-00000000.rexr") << "not this output's";
    fs::create_directory(d / (".shoot.tmp-" + dead + "-12345678"));
    std::ofstream(d / (".shoot.tmp-" + dead + "-12345678") + "/a.png") << "x";
    {
        StagedFile f(d / "out.rexr", false);
        CHECK(!fs::exists(d / (".out.tmp-" + dead + "-0badf00d.rexr")));
        CHECK(fs::exists(d / (".out.tmp-" + live + "-0badf00d.rexr")));
        CHECK(fs::exists(d / ".other.tmp-1-00000000.rexr"));
    }
    {
        StagedDir s(d / "shoot", false);
        CHECK(!fs::exists(d / (".shoot.tmp-" + dead + "-12345678")));
    }
    // Killed between moving the previous folder aside and moving the new one in: the
    // previous output is put back, not deleted.
    fs::create_directory(d / (".prev.old-" + dead + "-abcdef01"));
    std::ofstream(d / (".prev.old-" + dead + "-abcdef01") + "/keep.txt") << "the user's earlier result";
    CHECK(RemoveStaleTemporaries(d / "prev") == 0);
    CHECK(fs::exists(d / "prev/keep.txt"));
}

TEST_CASE("SIGTERM and SIGINT remove the temporaries of a running output", "[staged][faults]") {
    for (int sig : {SIGTERM, SIGINT}) {
        test::ScratchDir d;
        const pid_t p = ::fork();
        if (p == 0) {
            InstallTemporaryCleanup();
            StagedFile f(d / "out.exr", false);
            StagedDir s(d / "folder", false);
            std::ofstream(f.Path()) << "partial";
            std::ofstream(s.Path() + "/photo.png") << "partial";
            ::raise(sig);
            ::_exit(0);  // not reached
        }
        int st = 0;
        ::waitpid(p, &st, 0);
        CHECK(WIFSIGNALED(st));  // the process still ends as the signal says
        CHECK(WTERMSIG(st) == sig);
        CHECK(fs::is_empty(d.Path()));
    }
}
