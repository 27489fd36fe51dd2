// SPDX-License-Identifier: MIT
// screenlit fit INPUT -o OUT.rexr [--order N|auto] [--input-colorspace NAME] …
#include <chrono>
#include <cstdio>
#include <memory>

#include <OpenImageIO/imageio.h>

#include "command.h"
#include "screenlit/ocio.h"
#include "progress.h"
#include "screenlit/error.h"
#include "screenlit/fit.h"

namespace screenlit::cli {

namespace {

struct FitArgs {
    std::string input, output, order = "auto", colorspace, ocio_config, layout;  // layout "": compact, or full with --float
    int threads = 0, components = 0;
    double blend_width = 15.0, lambda = -1.0, lambert_prior = -1.0;
    bool float_coeffs = false, force = false, no_depth = false;
};

int RunFit(const FitArgs& a) {
    FitOptions opt;
    if (a.order != "auto") {
        try {
            size_t used = 0;
            opt.order = std::stoi(a.order, &used);
            if (used != a.order.size())
                throw std::invalid_argument("");
        } catch (const std::exception&) {
            throw Error("--order: expected a number 1-5 or 'auto', got '" + a.order + "'");
        }
        if (opt.order < 1)
            throw Error("--order: expected a number 1-5 or 'auto', got '" + a.order + "'");
    }
    if (a.output.size() < 5 || a.output.substr(a.output.size() - 5) != ".rexr")
        throw Error(a.output + ": the output must be a .rexr file");
    opt.lambda = a.lambda;
    opt.lambert_prior = a.lambert_prior;
    // Named colour spaces are checked before any file is read; without flags, the
    // calibration the capture names (if any).
    const bool flags = !a.ocio_config.empty() || !a.colorspace.empty();
    if (flags)
        opt.decode = MakeInputDecode(a.ocio_config, a.colorspace);
    const LightSet set = ReadLightSet(a.input);
    if (!flags)
        opt.decode = MakeInputDecode("", "", set);
    if (!opt.decode)
        opt.encoding = ParseInputEncoding(a.colorspace);
    opt.float_coefficients = a.float_coeffs;
    opt.components = a.components;
    if (a.components > 0 && (a.float_coeffs || a.layout == "full"))
        throw Error("--components sets the compact layout's planes; it does not go with --layout full or --float");
    if (a.float_coeffs && a.layout == "compact")
        throw Error("--float keeps every coefficient as a float: it goes with --layout full, not compact");
    opt.layout = !a.layout.empty() ? a.layout : a.float_coeffs ? "full" : "compact";
    opt.depth = !a.no_depth;
    opt.blend_width_deg = a.blend_width;
    opt.force = a.force;
    if (a.threads > 0)
        OIIO::attribute("threads", a.threads);
    const auto t0 = std::chrono::steady_clock::now();
    FitReport rep;
    {
        ProgressBar bar("fit");
        rep = FitCapture(set, opt, a.output, bar.Fn());
    }
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("fitted %zu photos (%dx%d, %s) with HSH order %d (%d terms), lambda %.4g, lambert prior %.4g\n",
                rep.photos, rep.width, rep.height, rep.encoding.c_str(), rep.order, (rep.order + 1) * (rep.order + 1),
                rep.lambda, rep.lambert_prior);
    std::printf("fit RMSE %.3f, leave-one-out RMSE %.3f (0-255 of linear values), %.2f s\n", rep.rmse,
                rep.loocv_rmse, secs);
    if (rep.layout == "compact")
        std::printf("compact layout: %d components (leaving out %.3f of signal above the photo noise %.3f), "
                    "planes to %.3g; relit RMSE added at the sampled lights %.3f (the full model's fit RMSE %.3f)\n",
                    rep.components, rep.signal_tail, rep.noise_sigma, rep.compact_step, rep.compact_rmse_added,
                    rep.full_rmse);
    if (rep.depth_min_mm != rep.depth_max_mm)
        std::printf("near field: the light evaluated on the estimated surface, %.1f to %.1f mm about the object point\n",
                    rep.depth_min_mm, rep.depth_max_mm);
    std::printf("wrote %s\n", a.output.c_str());
    return 0;
}

}  // namespace

RunFn SetupFit(CLI::App& cmd) {
    auto a = std::make_shared<FitArgs>();
    cmd.add_option("input", a->input, "capture.json or .lp file (image paths relative to it)")->required();
    cmd.add_option("-o,--output", a->output, "the relightable EXR to write (.rexr)")->required();
    cmd.add_option("--order", a->order, "HSH order 1-5, or auto (leave-one-out cross-validation)")
        ->capture_default_str();
    cmd.add_option("--lambda", a->lambda, "ridge regularisation weight on high orders (default: auto)");
    cmd.add_option("--lambert-prior", a->lambert_prior,
                   "weight of the pull towards each pixel's Lambertian lobe (0 = off; default: auto, by leave-one-out error)")
        ->check(CLI::Range(0.0, 10.0));
    cmd.add_option("--input-colorspace", a->colorspace,
                   "decode the photos as sRGB, linear, or a colour space of --ocio-config (default: 8/16-bit "
                   "sRGB, float linear)");
    cmd.add_option("--ocio-config", a->ocio_config, "an OCIO config (e.g. from screenlit graycard)");
    cmd.add_option("--threads", a->threads, "worker threads (default: all cores)")->check(CLI::Range(0, 256));
    cmd.add_option("--blend-width", a->blend_width, "degrees over which relit blends HSH into Lambert")
        ->check(CLI::Range(0.0, 90.0))->capture_default_str();
    cmd.add_option("--layout", a->layout,
                   "compact: a per-image basis of quantised planes, a few bytes per pixel (the default); full: every "
                   "coefficient, lossless (archival, research)")
        ->check(CLI::IsMember({"compact", "full"}));
    cmd.add_option("--components", a->components,
                   "compact layout: keep K planes (1-64; more: closer to the full model, larger and slower to open); "
                   "default: chosen from the signal they would leave out")
        ->check(CLI::Range(1, 64));
    cmd.add_flag("--float", a->float_coeffs, "the full layout with float coefficients (default half)");
    cmd.add_flag("--no-depth", a->no_depth,
                 "near field: evaluate the light on the plane z = 0, not on the surface estimated from the normals");
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a] { return RunFit(*a); };
}

}  // namespace screenlit::cli
