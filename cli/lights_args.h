// SPDX-License-Identifier: MIT
// screenlit CLI — lights from spheres in the photos, shared by `lights` and `fit --spheres`:
// the options, the estimate with its progress bar, and the files written (.lp, and a
// capture.json-style manifest when positions or intensities are known).
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

#include "screenlit/sphere_lights.h"

namespace screenlit::cli {

struct LightsArgs {
    std::vector<std::string> spheres;  ///< "auto" or x,y,r
    bool exact = false, drop_bad = false;
    std::string camera = "auto";       ///< auto (EXIF, else orthographic) | ortho | exif | focal_mm=F,sensor_mm=W
    double sphere_mm = 0.0;
    std::string intensity_roi;
    std::vector<std::string> exclude;  ///< N (photo, 1-based) or N:S (sphere S's detection only)
    std::string report;                ///< a per-photo, per-sphere table (TSV) to write
};

/// The options; `sphere_option` is "--sphere" (lights) or "--spheres" (fit).
void AddLightsOptions(CLI::App& cmd, LightsArgs& a, const std::string& sphere_option);

struct LightsResult {
    SphereLightsResult est;
    std::vector<size_t> kept;           ///< the photos written (all unless --drop-bad dropped some)
    std::string camera;                 ///< "orthographic" or "pinhole f=… mm, sensor … mm (from …)"
    std::string lp, manifest;           ///< the files written ("" when not)
};

/// Estimates the lights of `photos` and writes `output` (.lp: with OUTPUT.json beside when
/// positions or intensities are known; .json: the manifest alone), staged. Neither file may be
/// one of `inputs` (the command line's) or a photo, nor exist without `force`. A photo without a
/// direction is an Error naming it (all of them, up to five) unless --drop-bad.
LightsResult EstimateAndWriteLights(const std::vector<std::string>& photos, const LightsArgs& a,
                                    const std::string& output, const std::string& debug_dir,
                                    const std::vector<std::string>& inputs, bool force);
void PrintLightsSummary(const LightsResult& r, const std::vector<std::string>& photos);

}  // namespace screenlit::cli
