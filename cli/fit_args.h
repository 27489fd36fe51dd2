// SPDX-License-Identifier: MIT
// screenlit CLI — the options of a fit, shared by `fit` and `batch` (whose jobs are ordinary
// `screenlit fit` runs with the batch's options), and how jobs run: here (--local N) or as
// Slurm jobs (--slurm, docs/cluster.md).
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

#include "screenlit/fit.h"
#include "screenlit/light_set.h"

namespace screenlit::cli {

struct FitArgs {
    std::string order = "auto", colorspace, ocio_config, layout;  // layout "": compact, or full with --float
    int threads = 0, components = 0;
    double blend_width = 15.0, lambda = -1.0, lambert_prior = -1.0;
    bool float_coeffs = false, no_depth = false, no_shadows = false, no_reflectance = false;
};

/// Adds the model and decoding options of a fit to `cmd`.
void AddFitOptions(CLI::App& cmd, FitArgs& a);
/// The options as FitOptions (colour decoding resolved against `set`). Throws Error.
FitOptions MakeFitOptions(const FitArgs& a, const LightSet& set);
/// The options as `screenlit fit` arguments (without --threads), in a fixed order: a job's
/// command line, and the text whose hash says whether a finished output was made with them.
std::vector<std::string> FitArgv(const FitArgs& a);
/// The hash of FitArgv (a batch record's optionsHash).
std::string FitOptionsHash(const FitArgs& a);

/// Where jobs run: N workers here, or Slurm.
struct RunnerArgs {
    int local = 0;                     ///< --local N (0: not given)
    bool slurm = false;
    std::string partition;
    int max_running = 0;               ///< the job array's %K throttle (0: none)
    std::vector<std::string> sbatch_args;
    int job_cpus = 1;                  ///< Slurm: CPUs per job (the fit's --threads)
    bool wait = false;
};
void AddRunnerOptions(CLI::App& cmd, RunnerArgs& r, bool wait_option);

/// The photos' size, from the first photo's header. Throws Error.
void PhotoSize(const LightSet& set, int& width, int& height);
/// Memory per fit job (MiB) for Slurm's --mem, for the largest layout (order 5, full):
/// docs/cluster.md has the formula; the fit's peak RSS stays below it.
size_t JobMemMiB(int width, int height, size_t photos);

}  // namespace screenlit::cli
