// SPDX-License-Identifier: MIT
// screenlit — a monitor rig calibrated from a glossy sphere: a short shoot of the rig's planned
// patches (known screen positions) with a sphere at the object point; the highlight on the
// sphere in each photo gives the light's direction there, and each monitor's pose (centre,
// normal, up) is fitted to them (the camera's field width measured from the sphere's size) (Levenberg–Marquardt on the
// angles between the observed directions and the patches' vector irradiance). docs/lights.md.
#pragma once

#include <string>
#include <vector>

#include "screenlit/capture_config.h"
#include "screenlit/progress.h"
#include "screenlit/sphere_lights.h"

namespace screenlit {

struct CalibrateOptions {
    SphereLightsOptions lights;  ///< the sphere (hint, camera, diameter: with it the field width is measured)
    double max_rms_deg = 0.5;    ///< the fit's RMS residual above this: no pose fits, nothing written
};

struct MonitorChange {
    Vec3 center_before, center_after;
    double center_moved_mm = 0.0, normal_turned_deg = 0.0, up_turned_deg = 0.0;
};

struct CalibrateResult {
    CaptureConfig config;             ///< the calibrated configuration
    std::string json;                 ///< its text (the input's, with the poses and field width replaced)
    std::vector<std::string> photos;  ///< the shots used
    std::vector<double> residual_before_deg, residual_deg;  ///< per shot
    double rms_before_deg = 0.0, rms_deg = 0.0, max_deg = 0.0;
    std::vector<MonitorChange> monitors;
    double field_before_mm = 0.0, field_after_mm = 0.0;
    bool field_measured = false;      ///< from the sphere's size (else as configured)
    SphereFit sphere;
    int iterations = 0;
};

/// Calibrates `cfg` from the shoot `capture_json` (a capture.json planned from this rig: its shots'
/// patch.monitor and patch.rect_px). Error naming the file: a capture of another rig, fewer than
/// 6 shots per monitor (poses need them), no sphere, a photo without a highlight, or highlights
/// that fit no pose (the RMS residual said; nothing is returned to write).
CalibrateResult CalibrateRig(const CaptureConfig& cfg, const std::string& capture_json, const CalibrateOptions& opt,
                             const ProgressFn& progress = nullptr);

}  // namespace screenlit
