// SPDX-License-Identifier: MIT
// screenlit — a set of photos with the light each was taken under: read from an
// .lp file (RTIBuilder/relight convention) or a capture.json, written as .lp.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "screenlit/capture_config.h"

namespace screenlit {

struct LightSample {
    std::string file;        ///< as written in the manifest (relative or absolute)
    Vec3 direction;          ///< unit vector, x right, y up, z towards the camera
    double intensity = 1.0;  ///< relative brightness as recorded (light × exposure); the photo is divided by it
};

/// The physical geometry behind a capture.json's lights: what every shot's patch
/// was, so that the light can be computed at any point of the object, not only at the
/// object point (the near field of a monitor). Absent for .lp files.
struct LightGeometry {
    CaptureConfig config;         ///< the monitors and camera (embedded in capture.json)
    double irradiance_unit = 1.0; ///< S/π of intensity 1
    std::vector<int> monitor;     ///< per light
    std::vector<Quad> corners_mm; ///< per light: the lit patch
    /// Point lights instead of patches (a manifest of `screenlit lights` with positions, whose
    /// config has the camera only): per light its position, isotropic, 1/d² fall-off.
    std::vector<Vec3> point_mm;
};

struct LightSet {
    std::string source;      ///< the manifest file
    std::string base_dir;    ///< relative photo paths resolve against this
    std::vector<LightSample> lights;
    std::string black_frame; ///< optional photo to subtract from every shot
    std::shared_ptr<const LightGeometry> geometry;  ///< null when unknown (.lp)
    GrayCardSpec gray_card;  ///< capture.json: where the gray card is, if the config said
    ColorSpec color;         ///< capture.json: the calibration to decode the photos with
                             ///< (ocio_config resolved against base_dir; empty = none)

    /// The path of a photo: absolute as given, else relative to base_dir.
    std::string Resolve(const std::string& file) const;
};

/// The lights `idx` of `set` (in that order), with their geometry.
LightSet SubsetLights(const LightSet& set, const std::vector<size_t>& idx);

/// Hard limit on the number of lights in a manifest (checked before allocating).
constexpr size_t kMaxLights = 100000;

/// Reads an .lp file: first line the count N, then N lines "path x y z" (the path may
/// contain spaces; the three numbers are the last tokens). Vectors are normalised;
/// a count that differs from the lines, a zero or NaN vector or a light below the
/// horizon (z <= 0) is an Error naming the file and line.
LightSet ReadLp(const std::string& path);
/// Reads the shots of a capture.json (file, light.direction, light.intensity) and,
/// when the manifest carries them (config, irradiance_unit, patch corners), the geometry.
LightSet ReadCaptureJson(const std::string& path);
/// By extension: ".json" → ReadCaptureJson, anything else → ReadLp.
LightSet ReadLightSet(const std::string& path);

/// The text of an .lp file for these lights (paths as stored).
std::string LpText(const LightSet& set);

}  // namespace screenlit
