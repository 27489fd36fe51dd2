// SPDX-License-Identifier: MIT
// screenlit — a capture plan: which patch each shot lights, and the equivalent
// distant light (direction, relative intensity) of that patch at the object point.
#pragma once

#include <string>
#include <vector>

#include "screenlit/capture_config.h"
#include "screenlit/progress.h"

namespace screenlit {

struct Shot {
    int index = 0;
    std::string file;                   ///< the photo to take, relative to capture.json
    std::vector<std::string> patterns;  ///< one pattern image per monitor
    PatchSpec patch;
    Quad corners_mm;                    ///< the lit rectangle (TL, TR, BR, BL), object frame
    Vec3 direction;                     ///< unit light direction at the object point
    double intensity = 1.0;             ///< relative brightness (irradiance / irradiance_unit)
    /// Relative camera exposure of the photo (1 = the capture's reference exposure): dim,
    /// small patches are shot longer. The photo records intensity × exposure.
    double exposure = 1.0;
};

struct CapturePlan {
    CaptureConfig config;
    double irradiance_unit = 1.0;       ///< S/π (white radiance units) of intensity 1
    std::vector<Shot> shots;
    std::string black_file;             ///< empty when the config has no black frame
    std::vector<std::string> black_patterns;
};

/// The equivalent light vector of one lit patch at `point`, in units of full-white
/// radiance: s = S/π, where S is the vector irradiance (exact, or Clark's
/// approximation, as the config says). The patch radiance is the white level minus
/// the monitor's black level, i.e. what remains after the black frame is subtracted.
Vec3 PatchLightVector(const Monitor& mon, const Quad& corners, Vec3 point, LightModel model);

/// Builds the plan of a configuration. Photos are named images/NNN.<ext>
/// (`photo_extension`, default from the config).
CapturePlan MakePlan(const CaptureConfig& cfg, const std::string& photo_extension = "");

/// capture.json of a plan (schema: docs/capture.md). `dir` is where it will be written:
/// the config's colour calibration is named relative to it.
std::string CaptureJson(const CapturePlan& plan, const std::string& dir = "");

/// Writes patterns/NNN.png (one per shot; NNN_mK.png per monitor when there are
/// several), capture.json and lights.lp into `dir`, which must exist.
void WritePlanFiles(const CapturePlan& plan, const std::string& dir, bool patterns,
                    const ProgressFn& progress = nullptr);

}  // namespace screenlit
