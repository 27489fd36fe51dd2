// SPDX-License-Identifier: MIT
// screenlit — the capture configuration (JSON): monitors, camera, patch layout.
// The schema is documented in docs/capture.md.
#pragma once

#include <string>
#include <vector>

#include "screenlit/monitor.h"

namespace screenlit {

/// One patch to light: a rectangle on one monitor.
struct PatchSpec {
    int monitor = 0;
    PixelRect rect;
};

/// The camera. The simulator renders an orthographic view along −z of the region
/// [−field_w/2, field_w/2] × [−field_h/2, field_h/2] mm of the object plane.
struct CameraSpec {
    Vec3 position_mm{0, 0, 500};
    int width_px = 256, height_px = 192;
    double field_width_mm = 80.0;
    double FieldHeightMm() const { return field_width_mm * height_px / width_px; }
};

enum class LightModel { Exact, Clark };

/// A gray card in the camera's view: its rectangle in photo pixels and its reflectance.
struct GrayCardSpec {
    bool present = false;
    int roi[4] = {0, 0, 0, 0};  ///< x, y, w, h in camera pixels
    double reflectance = 0.18;
};

/// The colour calibration photos of this rig decode through (e.g. from screenlit graycard).
struct ColorSpec {
    std::string ocio_config;       ///< path; LoadCaptureConfig makes it absolute
    std::string input_colorspace;  ///< a colour space of that config (or a built-in)
};

struct CaptureConfig {
    std::string source;           ///< the file it was read from (for messages)
    std::string json;             ///< the configuration as read (copied into capture.json)
    std::string name;
    std::vector<Monitor> monitors;
    CameraSpec camera;
    std::vector<PatchSpec> patches;
    bool black_frame = true;      ///< plan an all-black shot (ambient + monitor black level)
    LightModel light_model = LightModel::Exact;
    std::string photo_extension = "jpg";
    /// Vector irradiance (in units of full-white radiance, divided by π) that counts as
    /// intensity 1. 0 = automatic: the brightest planned patch.
    double irradiance_unit = 0.0;
    GrayCardSpec gray_card;       ///< optional: where the card is (the simulator renders it there)
    ColorSpec color;              ///< optional: the calibration capture.json names
};

/// Reads and validates a configuration file. Throws Error("FILE: KEY: problem").
CaptureConfig LoadCaptureConfig(const std::string& path);
/// Parses a configuration from JSON text; `source` names it in error messages.
CaptureConfig ParseCaptureConfig(const std::string& json_text, const std::string& source);

}  // namespace screenlit
