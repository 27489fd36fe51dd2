// SPDX-License-Identifier: MIT
// screenlit — a monitor's pose and pixel grid in the object frame (millimetres).
#pragma once

#include "screenlit/patch_light.h"
#include "screenlit/vec3.h"

namespace screenlit {

/// A rectangle of monitor pixels: (x, y) is the top-left pixel, columns grow to the
/// right and rows grow downwards as on any display.
struct PixelRect {
    int x = 0, y = 0, w = 0, h = 0;
};

/// One monitor. `normal` points out of the screen towards the object; `up` is the
/// screen's up direction (orthogonal to `normal`). The screen's "right" — the
/// direction of increasing pixel column for someone looking at the screen from the
/// object — is right = up × normal. (For a monitor facing the object from the camera
/// side, screen-right is −x in the camera image: the camera and the screen face each
/// other.)
struct Monitor {
    Vec3 center_mm;
    Vec3 normal{0, 0, -1};
    Vec3 up{0, 1, 0};
    double width_mm = 0, height_mm = 0;
    int width_px = 0, height_px = 0;
    double white_level = 255;        ///< pixel value of the lit patch (0–255)
    double display_gamma = 2.2;      ///< display transfer: radiance ∝ (value/255)^γ
    double black_level = 0.0;        ///< radiance of a black pixel, relative to full white
    double profile_exponent = 0.0;   ///< angular profile L(θe) ∝ cos^k θe (0 = Lambertian)
    /// The RGB the camera records for the screen's white, relative (1,1,1 = neutral): a
    /// warm monitor, or a camera white-balanced for another light. The simulator tints
    /// with it; a gray card calibration removes it.
    double white_rgb[3] = {1.0, 1.0, 1.0};

    Vec3 Right() const { return Cross(up, normal); }
    /// Relative radiance of the lit patch (full white 255 = 1).
    double PatchRadiance() const;
    /// Point on the screen at fractional pixel coordinates (px, py): pixel edges sit
    /// at integers, (0,0) is the top-left corner of the screen.
    Vec3 PixelToMm(double px, double py) const;
    /// Corners of a pixel rectangle: top-left, top-right, bottom-right, bottom-left.
    Quad RectCorners(const PixelRect& r) const;
    /// The whole screen.
    Quad ScreenCorners() const { return RectCorners({0, 0, width_px, height_px}); }
};

}  // namespace screenlit
