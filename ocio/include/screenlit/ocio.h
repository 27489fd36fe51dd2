// SPDX-License-Identifier: MIT
// screenlit — OpenColorIO glue: decode photos from a named colour space to scene-linear,
// encode for display, and write the gray-card calibration as a complete OCIO config.
// OCIO's headers stay in ocio/src: users of this header do not compile them.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "screenlit/graycard.h"
#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"

namespace screenlit {

/// Converts interleaved RGB floats from a colour space of an OCIO config to the config's
/// scene_linear role. When the transform acts on each channel alone (a curve and a
/// diagonal matrix, as gray-card calibrations are), 8-bit input goes through exact
/// per-channel tables instead of the processor.
class OcioDecoder : public PixelDecode {
public:
    /// Error naming the config or the colour space when either is unusable.
    OcioDecoder(const std::string& config_path, const std::string& colorspace);
    ~OcioDecoder() override;
    void Apply(float* rgb, size_t pixels) const override;  ///< in place, any values
    /// With a per-channel transform: table[k] = the linear value of channel c for code k/255.
    const float* Table8(int c) const override;
    std::string Name() const override;  ///< "capture (OCIO path)"
    const std::string& ColorSpace() const;

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

/// Encodes scene-linear RGB for a display and view of a config (e.g. "sRGB", "Standard").
class OcioDisplayEncoder {
public:
    OcioDisplayEncoder(const std::string& config_path, const std::string& display, const std::string& view);
    ~OcioDisplayEncoder();
    void Apply(float* rgb, size_t pixels) const;

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};


/// Writes DIR/config.ocio (OCIO 2.1: `linear` = scene-linear Rec.709 reference with the
/// scene_linear role; `capture` = the camera's encoding → white-balanced linear, through
/// DIR/graycard.clf; `srgb` display encoding; `raw` data; display sRGB with views
/// Standard and Raw), DIR/graycard.clf and DIR/graycard.json. Validates the config,
/// writes every file under a temporary name and renames at the end.
void WriteGrayCardConfig(const std::string& dir, const GrayCardCalibration& cal, bool force);

/// The decode for `--ocio-config CONFIG --input-colorspace NAME`: nullptr when NAME is a
/// built-in (sRGB, linear, empty) and no config is named; with an unknown NAME and no
/// config, the config in $OCIO if set, else an Error listing the built-ins.
std::shared_ptr<const PixelDecode> MakeInputDecode(const std::string& config, const std::string& colorspace);

/// The same, but when neither flag is given, the calibration the capture names
/// (capture.json "color"), if any.
std::shared_ptr<const PixelDecode> MakeInputDecode(const std::string& config, const std::string& colorspace,
                                                   const LightSet& set);

}  // namespace screenlit
