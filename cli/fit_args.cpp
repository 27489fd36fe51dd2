// SPDX-License-Identifier: MIT
// The options of a fit and of where its jobs run (fit_args.h).
#include "fit_args.h"

#include "colour_args.h"
#include "command.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cstdio>

#include "screenlit/batch.h"
#include "screenlit/error.h"
#include "screenlit/ocio.h"

namespace screenlit::cli {

void AddFitOptions(CLI::App& cmd, FitArgs& a) {
    cmd.add_option("--order", a.order, "HSH order 1-5, or auto (leave-one-out cross-validation)")
        ->check(HshOrderCheck())
        ->capture_default_str();
    cmd.add_option("--lambda", a.lambda, "ridge regularisation weight on high orders (default: auto)");
    cmd.add_option("--lambert-prior", a.lambert_prior,
                   "weight of the pull towards each pixel's Lambertian lobe (0 = off; default: auto, by leave-one-out error)")
        ->check(CLI::Range(0.0, 10.0));
    AddColourOptions(cmd, a.colorspace, a.ocio_config, "a capture.json's calibration, else 8/16-bit sRGB, float linear");
    cmd.add_option("--threads", a.threads, "worker threads (default: all cores)")->check(CLI::Range(0, 256));
    cmd.add_option("--blend-width", a.blend_width, "degrees over which relit blends HSH into Lambert")
        ->check(CLI::Range(0.0, 90.0))
        ->capture_default_str();
    cmd.add_option("--layout", a.layout,
                   "compact: a per-image basis of quantised planes, a few bytes per pixel (the default); full: every "
                   "coefficient, lossless (archival, research)")
        ->check(CLI::IsMember({"compact", "full"}));
    cmd.add_option("--components", a.components,
                   "compact layout: keep K planes (1-64; more: closer to the full model, larger and slower to open); "
                   "default: chosen from the signal they would leave out")
        ->check(CLI::Range(1, 64));
    cmd.add_flag("--float", a.float_coeffs, "the full layout with float coefficients (default half)");
    cmd.add_flag("--no-depth", a.no_depth,
                 "near field: evaluate the light on the plane z = 0, not on the surface estimated from the normals");
    cmd.add_flag("--no-shadows", a.no_shadows,
                 "no horizon part: the Lambertian term beyond the sampled region without cast shadows (the paper's)");
    cmd.add_flag("--no-reflectance", a.no_reflectance,
                 "no reflectance layer: HSH alone models the highlights of shiny objects, and their normals are the "
                 "Lambertian fit's (the file stays version 2)");
}

FitOptions MakeFitOptions(const FitArgs& a, const LightSet& set) {
    FitOptions opt;
    try {
        opt.order = ParseHshOrder(a.order);
    } catch (const UsageError& e) {
        throw UsageError(std::string("--order: ") + e.what());
    }
    opt.lambda = a.lambda;
    opt.lambert_prior = a.lambert_prior;
    // Without flags, the calibration the capture names (if any).
    const bool flags = !a.ocio_config.empty() || !a.colorspace.empty();
    opt.decode = flags ? MakeInputDecode(a.ocio_config, a.colorspace) : MakeInputDecode("", "", set);
    if (!opt.decode)
        opt.encoding = ParseInputEncoding(a.colorspace);
    opt.float_coefficients = a.float_coeffs;
    opt.components = a.components;
    if (a.components > 0 && (a.float_coeffs || a.layout == "full"))
        throw UsageError("--components sets the compact layout's planes; it does not go with --layout full or --float");
    if (a.float_coeffs && a.layout == "compact")
        throw UsageError("--float keeps every coefficient as a float: it goes with --layout full, not compact");
    opt.layout = !a.layout.empty() ? a.layout : a.float_coeffs ? "full" : "compact";
    opt.depth = !a.no_depth;
    opt.shadows = !a.no_shadows;
    opt.reflectance = !a.no_reflectance;
    opt.blend_width_deg = a.blend_width;
    return opt;
}

std::vector<std::string> FitArgv(const FitArgs& a) {
    auto num = [](double v) {
        char s[40];
        std::snprintf(s, sizeof s, "%.17g", v);
        return std::string(s);
    };
    std::vector<std::string> v = {"--order", a.order, "--blend-width", num(a.blend_width)};
    if (a.lambda >= 0.0)
        v.insert(v.end(), {"--lambda", num(a.lambda)});
    if (a.lambert_prior >= 0.0)
        v.insert(v.end(), {"--lambert-prior", num(a.lambert_prior)});
    if (!a.colorspace.empty())
        v.insert(v.end(), {"--input-colorspace", a.colorspace});
    if (!a.ocio_config.empty())
        v.insert(v.end(), {"--ocio-config", a.ocio_config});
    if (!a.layout.empty())
        v.insert(v.end(), {"--layout", a.layout});
    if (a.components > 0)
        v.insert(v.end(), {"--components", std::to_string(a.components)});
    if (a.float_coeffs)
        v.push_back("--float");
    if (a.no_depth)
        v.push_back("--no-depth");
    if (a.no_shadows)
        v.push_back("--no-shadows");
    if (a.no_reflectance)
        v.push_back("--no-reflectance");
    return v;
}

std::string FitOptionsHash(const FitArgs& a) {
    std::string text;
    for (const std::string& s : FitArgv(a))
        text += s + ' ';
    return TextHash(text);
}

void AddRunnerOptions(CLI::App& cmd, RunnerArgs& r, bool wait_option) {
    auto* local = cmd.add_option("--local", r.local, "run the jobs here, N at a time (the default: --local 1)")
                      ->check(CLI::Range(1, 256));
    auto* slurm = cmd.add_flag("--slurm", r.slurm, "submit the jobs to Slurm (sbatch; docs/cluster.md)");
    local->excludes(slurm);
    cmd.add_option("--partition", r.partition, "Slurm: the partition to submit to")->needs(slurm);
    cmd.add_option("--max-running", r.max_running, "Slurm: at most K jobs of the array at once (%K)")
        ->check(CLI::Range(1, 100000))
        ->needs(slurm);
    cmd.add_option("--sbatch-arg", r.sbatch_args, "Slurm: an sbatch option passed through (repeatable), e.g. --sbatch-arg=--account=lab")
        ->allow_extra_args(false)
        ->needs(slurm);
    cmd.add_option("--job-cpus", r.job_cpus, "Slurm: CPUs per job (the fit's --threads)")
        ->check(CLI::Range(1, 256))
        ->needs(slurm);
    if (wait_option)
        cmd.add_flag("--wait", r.wait, "Slurm: wait until every job has ended, then summarise");
}

void PhotoSize(const LightSet& set, int& W, int& H) {
    const std::string first = set.Resolve(set.lights.at(0).file);
    auto in = OIIO::ImageInput::open(first);
    if (!in)
        throw Error(first + ": cannot open: " + OIIO::geterror());
    W = in->spec().width;
    H = in->spec().height;
}

size_t JobMemMiB(int W, int H, size_t N) {
    // Two bands of samples, two output bands of 3·36 + 9 floats per pixel, the JPEG decoders'
    // 16-row buffers, the process (OpenImageIO and its libraries); times 1.5.
    const double band = std::min(double(FitOptions{}.band_bytes), double(N) * W * H * 12.0);
    const double rows = std::max(16.0, band / (double(N) * W * 12.0));
    const double bytes = 2 * band + 2 * rows * W * (3 * 36 + 9) * 4.0 + double(N) * W * 16 * 12.0 + 384.0 * (1 << 20);
    return size_t(1.5 * bytes / (1 << 20)) + 1;
}

}  // namespace screenlit::cli
