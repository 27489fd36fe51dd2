// SPDX-License-Identifier: MIT
// screenlit adapt --config CFG (--scene S --material M --out DIR | --capture-dir DIR)
//                 [--threshold T] [--max-samples N] [--max-order N] [-o OUT.rexr]
#include <cstdio>
#include <filesystem>
#include <memory>

#include "colour_args.h"
#include "command.h"
#include "progress_bar.h"
#include "screenlit/adapt.h"
#include "screenlit/error.h"
#include "screenlit/ocio.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct AdaptArgs {
    std::string config, scene, material, out, capture_dir, output, photo_format = "exr", colorspace, ocio_config;
    double threshold = 4.0, noise = 0.002;
    int max_order = 5, max_samples = 120;
    uint64_t seed = 1;
    bool force = false;
};

// Exit statuses besides 0 (threshold reached), 1 (error) and 2 (usage).
constexpr int kStoppedAboveThreshold = 4;
constexpr int kWaitingForPhotos = 3;

int RunAdapt(const AdaptArgs& a) {
    const bool simulated = !a.out.empty();
    if (simulated == !a.capture_dir.empty())
        throw UsageError("adapt: give either --out DIR with --scene/--material (simulated) or --capture-dir DIR (a real shoot)");
    if (!simulated && (!a.scene.empty() || !a.material.empty()))
        throw UsageError("adapt: --scene and --material belong to the simulated source (--out DIR), not --capture-dir");
    const std::string dir = simulated ? a.out : a.capture_dir;
    const CaptureConfig cfg = LoadCaptureConfig(a.config);
    AdaptOptions opt;
    opt.threshold = a.threshold;
    opt.max_order = a.max_order;
    opt.max_samples = size_t(a.max_samples);
    if (!a.ocio_config.empty() || !a.colorspace.empty())
        opt.decode = MakeInputDecode(a.ocio_config, a.colorspace);
    else if (!cfg.color.input_colorspace.empty())
        opt.decode = MakeInputDecode(cfg.color.ocio_config, cfg.color.input_colorspace);
    if (!opt.decode)
        opt.encoding = ParseInputEncoding(a.colorspace);
    const std::string out = a.output.empty() ? dir + "/adapt.rexr" : a.output;
    RefuseToOverwriteInput(out, {a.config});
    RefuseToOverwriteInput(dir, {a.config});
    if (!a.output.empty() && !a.force && std::filesystem::exists(out))
        throw Error(out + ": already exists (use --force to replace it)");
    std::unique_ptr<CaptureSource> src =
        simulated ? MakeSimulatedSource(a.scene.empty() ? "sphere" : a.scene, a.material.empty() ? "glossy" : a.material,
                                        a.noise, a.seed, a.photo_format == "png")
                  : MakeFolderSource();
    AdaptResult res;
    {
        ProgressBar bar("fit");
        res = screenlit::RunAdapt(cfg, *src, opt, dir, out, bar.Fn());
    }
    const bool truth = !res.rounds.empty() && res.rounds.front().truth_rmse >= 0;
    std::printf("%-9s %5s %7s %11s %8s %8s%s\n", "iteration", "order", "samples", "patch px", "exposure", "rmse",
                truth ? "    truth" : "");
    for (const AdaptRound& r : res.rounds) {
        char patch[32], rmse[32];
        std::snprintf(patch, sizeof patch, "%dx%d", r.patch_w, r.patch_h);
        if (r.rmse < 0)
            std::snprintf(rmse, sizeof rmse, "%s", "-");
        else
            std::snprintf(rmse, sizeof rmse, "%.3f", r.rmse);
        std::printf("%-9d %5d %7zu %11s %7gx %8s", r.iteration, r.order, r.samples, patch, r.exposure, rmse);
        if (truth && r.truth_rmse >= 0)
            std::printf(" %8.3f", r.truth_rmse);
        std::printf("\n");
    }
    switch (res.status) {
        case AdaptResult::Status::Done:
            std::printf("done: rmse %.3f <= threshold %g after %zu photos at order %d\n", res.rounds.back().rmse,
                        a.threshold, res.rounds.back().samples, res.rounds.back().order);
            std::printf("wrote %s, %s/adapt.csv, %s/adapt.png\n", out.c_str(), dir.c_str(), dir.c_str());
            return 0;
        case AdaptResult::Status::ThresholdNotReached:
            std::printf("stopped above the threshold: rmse %.3f > %g: %s\n", res.rounds.back().rmse, a.threshold,
                        res.message.c_str());
            std::printf("wrote %s (the fit of iteration %d, the least error), %s/adapt.csv, %s/adapt.png\n",
                        out.c_str(), res.chosen, dir.c_str(), dir.c_str());
            return kStoppedAboveThreshold;
        case AdaptResult::Status::WaitingForPhotos:
            std::printf("waiting for photos: %s\n", res.message.c_str());
            return kWaitingForPhotos;
    }
    return 1;
}

}  // namespace

RunFn SetupAdapt(CLI::App& cmd) {
    auto a = std::make_shared<AdaptArgs>();
    cmd.add_option("--config", a->config, "capture configuration (JSON): the monitors and camera")->required();
    cmd.add_option("--out", a->out, "simulated: the folder of the adaptive capture");
    cmd.add_option("--scene", a->scene, "simulated: sphere | relief | stone (default sphere)");
    cmd.add_option("--material", a->material, "simulated: matte | glossy (default glossy)");
    cmd.add_option("--noise", a->noise, "simulated: Gaussian noise sigma, linear units")
        ->check(CLI::Range(0.0, 1.0))->capture_default_str();
    cmd.add_option("--seed", a->seed, "simulated: noise seed")->capture_default_str();
    cmd.add_option("--photo-format", a->photo_format, "simulated: exr (linear) or png (8-bit sRGB)")
        ->check(CLI::IsMember({"exr", "png"}))->capture_default_str();
    cmd.add_option("--capture-dir", a->capture_dir,
                   "a real shoot: each run writes the next round's patterns and waits for its photos");
    cmd.add_option("--threshold", a->threshold, "stop at this leave-one-out RMSE (0-255 of linear values)")
        ->capture_default_str();
    cmd.add_option("--max-samples", a->max_samples, "never plan more photos than this")
        ->check(CLI::Range(1, 100000))->capture_default_str();
    cmd.add_option("--max-order", a->max_order, "highest HSH order")->check(CLI::Range(1, 5))->capture_default_str();
    cmd.add_option("-o,--output", a->output, "the final .rexr (default DIR/adapt.rexr)");
    AddColourOptions(cmd, a->colorspace, a->ocio_config, "the config's calibration, else 8/16-bit sRGB, float linear");
    cmd.add_flag("--force", a->force, "replace an existing -o file");
    return [a] { return RunAdapt(*a); };
}

}  // namespace screenlit::cli
