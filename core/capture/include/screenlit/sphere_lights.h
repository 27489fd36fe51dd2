// SPDX-License-Identifier: MIT
// screenlit — lights from the photos ("highlight RTI"): find the glossy spheres in a stack
// of photos, the light's highlight on each sphere in each photo, and the light's direction
// by mirror reflection of the view ray on the sphere's normal there (orthographic, or
// a pinhole camera of known focal length); with two spheres or more the directions are
// averaged and, with the spheres' size known, the light's position triangulated.
// docs/lights.md describes the method and its limits.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "screenlit/photo_stack.h"
#include "screenlit/progress.h"
#include "screenlit/vec3.h"

namespace screenlit {

/// A circle in image pixels: x right, y down, the top-left corner of the image at (0, 0)
/// (pixel centres at i + 0.5).
struct SphereCircle {
    double x = 0, y = 0, r = 0;
};

struct SphereLightsOptions {
    std::vector<SphereCircle> spheres;  ///< hints (refined), or the circles (exact); empty: find them
    bool exact = false;                 ///< the given circles are used as they are
    double focal_mm = 0.0;              ///< with sensor_mm: a pinhole camera (else orthographic)
    double sensor_mm = 0.0;             ///< sensor width
    double sphere_diameter_mm = 0.0;    ///< the spheres' real size: positions, and the object frame's scale
    int intensity_roi[4] = {0, 0, 0, 0};///< x, y, w, h of a matte region: relative intensities (w = 0: none)
    InputEncoding encoding = InputEncoding::Auto;
    const PixelDecode* decode = nullptr;
    /// Detections to leave out (relight's users' "delete this highlight"): {photo, sphere}, both
    /// 0-based, sphere −1 for all of them; their highlight's problem becomes "excluded". A photo
    /// excluded on one sphere keeps the others'.
    std::vector<std::pair<size_t, int>> exclude;
};

/// One sphere as found: its silhouette and, in a pinhole camera, its cone of rays.
struct SphereFit {
    SphereCircle circle;        ///< the silhouette's best circle (perspective: its mean radius)
    Vec3 axis{0, 0, -1};        ///< the ray to its centre (camera frame; orthographic: −z)
    double sin_half = 0.0;      ///< radius / distance (perspective)
    double edge_rms_px = 0.0;   ///< the silhouette's residual
    int edge_points = 0;
    Vec3 center_mm;             ///< in the object frame, when the size is known
};

struct PhotoHighlight {
    bool ok = false;
    std::string problem;   ///< why not ok: "no highlight", "two highlights (…)", "on the rim"
    double x = 0, y = 0;   ///< image position (pixels)
    Vec3 normal;           ///< the sphere's normal there
    Vec3 direction;        ///< the light's direction the mirror gives
    bool clipped = false;  ///< the highlight is saturated
};

struct SphereLightsResult {
    int width = 0, height = 0;
    std::vector<SphereFit> spheres;
    std::vector<std::vector<PhotoHighlight>> highlights;  ///< [photo][sphere]
    std::vector<Vec3> directions;          ///< per photo: the light at the object (unit); zero if none
    std::vector<std::string> problems;     ///< per photo: "" or why it has no direction
    std::vector<double> disagreement_deg;  ///< per photo: the largest angle between two spheres' (NaN: one)
    bool has_positions = false;            ///< every usable photo has a position
    std::string positions_note;            ///< why not, when the size was given; or how one-sphere photos were placed
    std::vector<Vec3> positions_mm;        ///< per photo, object frame (origin on the table under the image centre)
    std::vector<double> intensities;       ///< per photo, relative (median 1); 1 without a region
    double camera_distance_mm = 0.0;       ///< object frame: the camera at (0, 0, this)
    double field_width_mm = 0.0;           ///< the table width the image spans (0: scale unknown)
};

/// Everything above from the photos. Error (one line, naming the file) when the photos
/// differ in size, no sphere is found (where it looked, and how to give --sphere), a sphere
/// crosses the image edge. Photos whose highlight is missing or ambiguous on every sphere are
/// kept, with their problem said; the caller decides.
SphereLightsResult EstimateLights(const std::vector<std::string>& photos, const SphereLightsOptions& opt,
                                  const ProgressFn& progress = nullptr);

/// For --debug: a crop of each sphere per photo with the fitted circle and the highlight
/// drawn (DIR/sphere_S_PHOTO.png), the per-pixel maximum with the spheres
/// (DIR/spheres.png) and a polar plot of the lights (DIR/lights_polar.png).
void WriteLightsDebug(const SphereLightsResult& res, const std::vector<std::string>& photos,
                      const SphereLightsOptions& opt, const std::string& dir);

/// The photos named on a command line: image files as given, a folder's image files (by
/// extension, sorted by name), or the photos of an .lp or capture.json (in its order).
/// Error naming what is missing or holds no photo.
std::vector<std::string> CollectPhotos(const std::vector<std::string>& args);

/// A pinhole camera from a photo's EXIF: the focal length and either the 35 mm equivalent
/// (sensor 36 mm) or the focal plane resolution. False when the file does not say.
bool ExifCamera(const std::string& photo, double& focal_mm, double& sensor_mm);

/// The mirror reflection of `view` (unit, towards the camera) on `normal`.
inline Vec3 MirrorLight(Vec3 normal, Vec3 view) { return normal * (2.0 * Dot(normal, view)) - view; }

}  // namespace screenlit
