// SPDX-License-Identifier: MIT
// screenlit fit INPUT -o OUT.rexr [--order N|auto] [--input-colorspace NAME] … [--tiles N [--local M | --slurm …]]
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <thread>

#include <OpenImageIO/imageio.h>

#include "command.h"
#include "fit_args.h"
#include "jobs.h"
#include "lights_args.h"
#include "progress_bar.h"
#include "screenlit/batch.h"
#include "screenlit/error.h"
#include "screenlit/fit.h"
#include "screenlit/ocio.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace fs = std::filesystem;

namespace {

struct FitCmd {
    std::string input, output;
    FitArgs fit;
    LightsArgs lights;  // --spheres: the lights from spheres in the photos first
    RunnerArgs run;
    int tiles = 0;
    bool force = false, keep_tiles = false;
    // Set by the jobs this command (or batch) starts: docs/cluster.md.
    std::string stage, work, record;
    int tile = -1;
};

void PrintReport(const FitReport& rep, double secs, const std::string& out) {
    std::printf("fitted %zu photos (%dx%d, %s) with HSH order %d (%d terms), lambda %.4g, lambert prior %.4g\n",
                rep.photos, rep.width, rep.height, rep.encoding.c_str(), rep.order, (rep.order + 1) * (rep.order + 1),
                rep.lambda, rep.lambert_prior);
    // One line on the error of what was written (the file's model against its photos), and for a
    // compact file what the lossless layout would give instead.
    if (rep.layout == "compact")
        std::printf("the file (compact layout, %d components) fits its photos with RMSE %.3f (0-255 of linear values; "
                    "--layout full: %.3f, the compact encoding adds %.3f relit at the sampled lights); "
                    "leave-one-out RMSE %.3f; %.2f s\n",
                    rep.components, rep.rmse, rep.full_rmse, rep.compact_rmse_added, rep.loocv_rmse, secs);
    else
        std::printf("the file (full layout) fits its photos with RMSE %.3f (0-255 of linear values); "
                    "leave-one-out RMSE %.3f; %.2f s\n",
                    rep.rmse, rep.loocv_rmse, secs);
    if (rep.layout == "compact")
        std::printf("compact layout: the components leave out %.3f of signal above the photo noise %.3f; planes to %.3g\n",
                    rep.signal_tail, rep.noise_sigma, rep.compact_step);
    if (rep.depth_min_mm != rep.depth_max_mm)
        std::printf("near field: the light evaluated on the estimated surface, %.1f to %.1f mm about the object point\n",
                    rep.depth_min_mm, rep.depth_max_mm);
    if (!rep.cast_shadows.empty())
        std::printf("cast shadows %s\n", rep.cast_shadows.c_str());
    if (rep.reflectance)
        std::printf("reflectance: a specular lobe on %.1f %% of the pixels (the sample found one on %.1f %% of those "
                    "with a signal); the coefficients model what the lobes leave\n",
                    100.0 * rep.lobe_share, 100.0 * rep.lobe_share_sample);
    else if (rep.lobe_share_sample > 0.0)
        std::printf("reflectance: none (a lobe on %.2f %% of the sample's pixels with a signal, under 1 %%)\n",
                    100.0 * rep.lobe_share_sample);
    std::printf("wrote %s\n", out.c_str());
}

std::string Join(const std::vector<std::string>& v) {
    std::string s;
    for (const std::string& a : v)
        s += (s.empty() ? "" : " ") + a;
    return s;
}

std::string HostName() {
    char h[256] = {};
    gethostname(h, sizeof h - 1);
    return h;
}

std::string JobName() {
    const char* a = std::getenv("SLURM_ARRAY_JOB_ID");
    const char* t = std::getenv("SLURM_ARRAY_TASK_ID");
    const char* j = std::getenv("SLURM_JOB_ID");
    if (a && t)
        return std::string("slurm:") + a + "_" + t;
    if (j)
        return std::string("slurm:") + j;
    return "local:" + std::to_string(getpid()) + "@" + HostName();
}

double PeakRssMiB() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return double(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

std::string PartPath(const std::string& work, int i) {
    char name[32];
    std::snprintf(name, sizeof name, "tile-%04d.part", i);
    return (fs::path(work) / name).string();
}

// The common start of every job's command line: this fit, with its options.
std::vector<std::string> JobArgv(const FitCmd& a, int threads) {
    std::vector<std::string> v = {SelfExe(), "fit", fs::absolute(a.input).string(), "-o",
                                  fs::absolute(a.output).string()};
    for (const std::string& s : FitArgv(a.fit))
        v.push_back(s);
    if (a.force)
        v.push_back("--force");
    v.insert(v.end(), {"--threads", std::to_string(threads)});
    return v;
}

// --tiles N: a plan, N tile jobs, an assembly; here or on Slurm. A rerun redoes only what is missing.
int RunTiled(const FitCmd& a, const LightSet& set, const FitOptions& opt) {
    std::error_code ec;
    if (!a.force && fs::exists(a.output, ec))  // before any job is started
        throw Error(a.output + ": already exists (use --force to replace it)");
    if (a.run.slurm)
        CheckSlurmReachable();
    const std::string work = fs::absolute(a.output + ".tiles").string();
    fs::create_directories(fs::path(work) / "logs");
    const std::string plan = (fs::path(work) / "plan.json").string();
    const auto t0 = std::chrono::steady_clock::now();
    const int cores = int(std::max(1u, std::thread::hardware_concurrency()));
    auto stage_argv = [&](const std::string& stage, int threads) {
        std::vector<std::string> v = JobArgv(a, threads);
        v.insert(v.end(), {"--tiles", std::to_string(a.tiles), "--work", work, "--stage", stage});
        if (a.keep_tiles)
            v.push_back("--keep-tiles");
        return v;
    };
    if (!a.run.slurm) {
        const int workers = std::max(1, a.run.local);
        const int H = FitPlanStage(set, opt, a.output, plan);
        const auto ranges = TileRows(H, a.tiles);
        std::vector<Job> jobs;
        for (size_t i = 0; i < ranges.size(); ++i) {
            if (TilePartDone(PartPath(work, int(i)), plan, int(i), a.tiles))
                continue;  // done by an earlier run
            std::vector<std::string> v = stage_argv("tile", std::max(1, cores / workers));
            v.insert(v.end(), {"--tile", std::to_string(i)});
            jobs.push_back(Job{"tile " + std::to_string(i), v, (fs::path(work) / "logs" / ("tile-" + std::to_string(i) + ".log")).string()});
        }
        const std::vector<int> rc = RunLocal(jobs, workers, "tiles");
        for (size_t i = 0; i < rc.size(); ++i)
            if (rc[i] != 0)
                throw Error(a.output + ": " + jobs[i].name + " failed (exit " + std::to_string(rc[i]) +
                            "; its log: " + jobs[i].log + "); run the same command again to redo the failed tiles");
        std::vector<std::string> parts;
        for (size_t i = 0; i < ranges.size(); ++i)
            parts.push_back(PartPath(work, int(i)));
        FitReport rep;
        {
            ProgressBar bar("assemble");
            rep = FitAssembleStage(plan, parts, a.output, a.force, bar.Fn());
        }
        if (!a.keep_tiles)
            fs::remove_all(work);
        PrintReport(rep, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), a.output);
        return 0;
    }
    // Slurm: the plan job, then the tile array (afterok), then the assembly (afterok). With a
    // current plan from an earlier run, only the tiles without a part are submitted.
    const RunnerArgs& r = a.run;
    int W = 0, H = 0;
    PhotoSize(set, W, H);
    const auto ranges = TileRows(H, a.tiles);
    const size_t mem = JobMemMiB(W, H, set.lights.size());
    const bool have_plan = FitPlanCurrent(set, opt, plan);
    std::string after;
    if (!have_plan)
        after = SubmitSlurm({Job{"plan", stage_argv("plan", r.job_cpus), (fs::path(work) / "logs" / "plan.log").string()}},
                            r, work, "plan", mem);
    std::vector<Job> jobs;
    for (size_t i = 0; i < ranges.size(); ++i) {
        if (have_plan && TilePartDone(PartPath(work, int(i)), plan, int(i), a.tiles))
            continue;
        std::vector<std::string> v = stage_argv("tile", r.job_cpus);
        v.insert(v.end(), {"--tile", std::to_string(i)});
        jobs.push_back(Job{"tile " + std::to_string(i), v,
                           (fs::path(work) / "logs" / ("tile-" + std::to_string(i) + ".log")).string()});
    }
    std::vector<std::string> ids;
    if (!after.empty())
        ids.push_back(after);
    if (!jobs.empty()) {
        after = SubmitSlurm(jobs, r, work, "tiles", mem, after);
        ids.push_back(after);
    }
    std::vector<std::string> asm_argv = stage_argv("assemble", r.job_cpus);
    asm_argv.push_back("--keep-tiles");  // the log is read here, then the folder removed
    const std::string log = (fs::path(work) / "logs" / "assemble.log").string();
    fs::remove(log);
    ids.push_back(SubmitSlurm({Job{"assemble", asm_argv, log}}, r, work, "assemble", mem, after));
    std::printf("submitted to Slurm: %s%zu of %zu tiles, the assembly (jobs %s; logs in %s/logs)\n",
                have_plan ? "" : "the plan, ", jobs.size(), ranges.size(), Join(ids).c_str(), work.c_str());
    std::fflush(stdout);
    SlurmWait(ids, "tiles", ranges.size(), [&] {
        size_t n = 0;
        for (size_t i = 0; i < ranges.size(); ++i)
            n += fs::exists(PartPath(work, int(i))) ? 1 : 0;
        return n;
    });
    std::ifstream in(log);
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);)
        lines.push_back(line);
    const bool ok = !lines.empty() && lines.back().rfind("wrote ", 0) == 0 && fs::exists(a.output);
    if (!ok)
        throw Error(a.output + ": the Slurm jobs did not finish it (logs in " + work +
                    "/logs); run the same command again to redo what failed");
    for (const std::string& l : lines)
        if (l.find('\r') == std::string::npos)
            std::printf("%s\n", l.c_str());
    if (!a.keep_tiles)
        fs::remove_all(work);
    return 0;
}

// One stage of a tiled fit, as its job runs it.
int RunStage(const FitCmd& a, const LightSet& set, const FitOptions& opt) {
    if (a.work.empty() || a.tiles < 1)
        throw UsageError("--stage needs --work DIR and --tiles N");
    const std::string plan = (fs::path(a.work) / "plan.json").string();
    if (a.stage == "plan") {
        FitPlanStage(set, opt, a.output, plan);
        std::printf("wrote %s\n", plan.c_str());
        return 0;
    }
    if (a.stage == "tile") {
        const std::string part = PartPath(a.work, a.tile);
        const bool did = FitTileStage(set, opt, plan, a.tile, a.tiles, part);
        std::printf("%s %s\n", did ? "wrote" : "kept (already done)", part.c_str());
        return 0;
    }
    const int H = FitPlanHeight(plan);  // the plan the tiles were fitted with (their parts are stamped with it)
    std::vector<std::string> parts;
    for (size_t i = 0; i < TileRows(H, a.tiles).size(); ++i)
        parts.push_back(PartPath(a.work, int(i)));
    const auto t0 = std::chrono::steady_clock::now();
    const FitReport rep = FitAssembleStage(plan, parts, a.output, a.force);
    PrintReport(rep, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), a.output);
    if (!a.keep_tiles)
        fs::remove_all(a.work);
    return 0;
}

int RunFit(const FitCmd& a) {
    if (a.output.size() < 5 || a.output.substr(a.output.size() - 5) != ".rexr")
        throw UsageError(a.output + ": the output must be a .rexr file");
    if ((a.run.slurm || a.run.local > 0) && a.tiles < 1 && a.stage.empty())
        throw UsageError("--local and --slurm run a tiled fit's jobs: give --tiles N (for many captures: screenlit batch)");
    if (!a.stage.empty() && a.stage != "plan" && a.stage != "tile" && a.stage != "assemble")
        throw UsageError("--stage: expected plan, tile or assemble");
    const auto t0 = std::chrono::steady_clock::now();
    BatchRecord rec;
    if (!a.record.empty()) {  // a batch job: its record beside the output
        rec.name = fs::path(a.record).stem().string();
        rec.input = a.input;
        rec.output = a.output;
        rec.status = "running";
        rec.options_hash = FitOptionsHash(a.fit);
        rec.job = JobName();
        rec.host = HostName();
        rec.started = UtcNow();
        WriteBatchRecord(a.record, rec);
    }
    try {
        if (!a.fit.ocio_config.empty() || !a.fit.colorspace.empty())
            MakeInputDecode(a.fit.ocio_config, a.fit.colorspace);  // named colour spaces checked before any file is read
        std::string manifest = a.input;
        if (!a.lights.spheres.empty()) {  // photos and spheres: the lights first, written beside the output
            if (!a.stage.empty() || a.tiles > 0 || !a.record.empty())
                throw UsageError("--spheres: run screenlit lights first, then fit its .lp (a tiled or batch fit reads one manifest)");
            const std::vector<std::string> photos = CollectPhotos({a.input});
            const std::string lp = a.output.substr(0, a.output.size() - 5) + ".lights.lp";
            const LightsResult lr = EstimateAndWriteLights(photos, a.lights, lp, "", {a.input}, a.force);
            PrintLightsSummary(lr, photos);
            manifest = lr.manifest.empty() ? lr.lp : lr.manifest;
        }
        const LightSet set = ReadLightSet(manifest);
        FitOptions opt = MakeFitOptions(a.fit, set);
        opt.force = a.force;
        if (a.fit.threads > 0)
            OIIO::attribute("threads", a.fit.threads);
        if (!rec.name.empty())
            rec.inputs_hash = InputsHash(set);
        if (!a.stage.empty())
            return RunStage(a, set, opt);
        if (a.tiles > 0)
            return RunTiled(a, set, opt);
        FitReport rep;
        {
            ProgressBar bar("fit");
            rep = FitCapture(set, opt, a.output, bar.Fn());
        }
        const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        PrintReport(rep, secs, a.output);
        if (!rec.name.empty()) {
            rec.status = "done";
            rec.finished = UtcNow();
            rec.wall_s = secs;
            rec.peak_rss_mib = PeakRssMiB();
            rec.fit_rmse = rep.rmse;
            std::error_code ec;
            rec.bytes = uint64_t(fs::file_size(a.output, ec));
            rec.width = rep.width;
            rec.height = rep.height;
            rec.photos = int(rep.photos);
            rec.order = rep.order;
            WriteBatchRecord(a.record, rec);
        }
        return 0;
    } catch (const std::exception& e) {
        if (!rec.name.empty()) {
            rec.status = "failed";
            rec.reason = WithFinalNames(e.what());
            rec.finished = UtcNow();
            rec.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            rec.peak_rss_mib = PeakRssMiB();
            WriteBatchRecord(a.record, rec);
        }
        throw;
    }
}

}  // namespace

RunFn SetupFit(CLI::App& cmd) {
    auto a = std::make_shared<FitCmd>();
    cmd.add_option("input", a->input,
                   "capture.json or .lp file (image paths relative to it); with --spheres, photos (a folder)")
        ->required();
    cmd.add_option("-o,--output", a->output, "the relightable EXR to write (.rexr)")->required();
    AddFitOptions(cmd, a->fit);
    AddLightsOptions(cmd, a->lights, "--spheres");
    for (const char* name : {"--spheres", "--sphere-exact", "--camera", "--sphere-mm", "--intensity-roi", "--drop-bad",
                             "--exclude", "--report"})
        cmd.get_option(name)->group("Lights from spheres (INPUT: photos; screenlit lights)");
    cmd.add_flag("--force", a->force, "replace an existing output");
    cmd.add_option("--tiles", a->tiles,
                   "split the image into N row ranges fitted as separate jobs (with --local M or --slurm), "
                   "assembled into the same file a single fit writes")
        ->check(CLI::Range(1, 4096));
    AddRunnerOptions(cmd, a->run, false);
    cmd.add_flag("--keep-tiles", a->keep_tiles, "keep OUT.rexr.tiles/ (the plan, the parts, the logs) after assembly");
    // What the jobs of --tiles and of `screenlit batch` are started with (docs/cluster.md).
    cmd.add_option("--stage", a->stage, "a tiled fit's stage: plan, tile or assemble (its jobs)")->group("");
    cmd.add_option("--tile", a->tile, "the tile of --stage tile")->group("");
    cmd.add_option("--work", a->work, "the tiles' folder of --stage")->group("");
    cmd.add_option("--record", a->record, "a batch job's JSON record (status, time, memory, RMSE, hashes)")->group("");
    return [a] { return RunFit(*a); };
}

}  // namespace screenlit::cli
