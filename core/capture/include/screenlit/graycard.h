// SPDX-License-Identifier: MIT
// screenlit — gray-card white balance: a robust mean of the card in a photo, decoded to
// linear, and the per-channel gains that make it neutral at its known reflectance.
#pragma once

#include <string>

#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"

namespace screenlit {

struct GrayCardCalibration {
    double reflectance = 0.18;
    double card_mean[3] = {0, 0, 0};   ///< linear card values before correction
    double gains[3] = {1, 1, 1};       ///< per-channel gains: card → reflectance
    std::string source_image, source_colorspace;  ///< the built-in decode: "sRGB" or "linear"
    std::string black_image;           ///< the black frame subtracted first (may be empty)
    double expected = 1.0;             ///< what a white card records there once calibrated
    double card_height_mm = 0.0;       ///< from a capture with geometry: the card's height found from its shading
    int roi[4] = {0, 0, 0, 0};         ///< x, y, w, h in pixels
    size_t pixels_used = 0, pixels_rejected = 0;
    bool non_neutral = false;          ///< the gains differ by more than 3x: probably not a gray card
};

/// Measures the card in `roi` (x, y, w, h) of `image`: pixels with a clipped channel
/// (≥ 0.99 of full scale in integer files) and outliers (beyond 3.5 robust sigmas of the
/// per-channel median) are rejected; the rest are averaged. With a `black` frame, it is
/// subtracted first (linear). gains = reflectance · expected / card, where `expected` is
/// what a white card there should record after calibration: 1 for a lone photo (the card
/// faces the light), and from a capture the light's n·s at the card in the fit's units.
/// Errors: ROI outside the image, a card that is mostly clipped, or black.
GrayCardCalibration MeasureGrayCard(const std::string& image, const int roi[4], double reflectance, InputEncoding enc,
                                    const std::string& black = "", double expected = 1.0);

/// The card in a capture (capture.json with its geometry, or .lp): measured in the shot
/// that lights it most, less the black frame, with `expected` = n·s of that shot at the
/// card's centre (the fit's near-field light, at the card's height: the height at which the
/// card's brightness across the shots is most consistent with the patches' fall-off), so
/// calibrated photos divided by their intensity give the card its reflectance.
GrayCardCalibration MeasureGrayCardInCapture(const LightSet& set, const int roi[4], double reflectance,
                                             InputEncoding enc);

}  // namespace screenlit
