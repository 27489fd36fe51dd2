// SPDX-License-Identifier: MIT
// screenlit — the paper's extrapolation study (Figure 9): fit the lights within a cone
// of the zenith with each model, relight the rest, RMSE per zenith bin. Inside the cone
// the error is interpolation error, measured on held-out lights there.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "screenlit/evaluate.h"
#include "screenlit/fit.h"

namespace screenlit {

struct StudyOptions {
    double fit_below_deg = 45.0;
    int max_order = 4;              ///< hsh1 … hshN with N ≤ this (and feasible)
    InputEncoding encoding = InputEncoding::Auto;
    std::shared_ptr<const PixelDecode> decode;  ///< an OCIO decode instead of `encoding`
    double blend_width_deg = 15.0;
    int holdout_every = 4;          ///< inside the cone every k-th light is held out
    double lambert_prior = -1.0;    ///< for the blend model; < 0 = FitOptions' default
    std::string layout = "compact"; ///< of every fitted model's file: what users get (compact) or full
    bool shadows = true;            ///< the blend model's cast shadows (FitOptions::shadows); never the references'
};

struct StudyRow {
    std::string model;
    double zenith_min, zenith_max;
    size_t count;
    double rmse;
};

struct StudyResult {
    std::vector<std::string> models;  ///< hsh1…hshN, lambert, blend
    std::vector<StudyRow> rows;       ///< per model and bin with lights (never NaN)
    std::vector<StudyRow> overall;    ///< per model: all lights beyond the cone
    std::vector<std::string> notes;   ///< what could not be measured, and why
    size_t inside = 0, outside = 0;
    int blend_order = 0;
};

/// Runs the study (temporary .rexr files in a scratch folder, removed at the end).
StudyResult RunStudy(const LightSet& set, const StudyOptions& opt, const ProgressFn& progress = nullptr);

}  // namespace screenlit
