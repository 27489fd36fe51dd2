// SPDX-License-Identifier: MIT
// screenlit — the photos of a capture, opened together and read in row bands, decoded
// to scene-linear RGB. Never holds more than the requested band.
#pragma once

#include <memory>
#include <string>
#include <vector>

namespace screenlit {

/// How integer pixel values are decoded. Auto: 8/16-bit integer files are sRGB
/// (unless their metadata says linear), float/half files are linear.
enum class InputEncoding { Auto, SRGB, Linear };
InputEncoding ParseInputEncoding(const std::string& name);  ///< "", "sRGB", "linear"…

/// A decode from a camera's encoding to scene-linear RGB beyond the built-in sRGB/linear
/// (an OCIO colour space: ocio/). Applied to the file's values scaled to 0..1.
class PixelDecode {
public:
    virtual ~PixelDecode() = default;
    virtual void Apply(float* rgb, size_t pixels) const = 0;  ///< interleaved RGB, in place
    /// For 8-bit input, exact per-channel tables (256 entries) when the decode acts on
    /// each channel alone; nullptr otherwise.
    virtual const float* Table8(int channel) const = 0;
    virtual std::string Name() const = 0;
};

class PhotoStack {
public:
    /// Opens every file; all must share one size (Error naming the first that does not).
    /// With `decode`, every photo is decoded by it (and `enc` is ignored).
    PhotoStack(const std::vector<std::string>& files, InputEncoding enc, const PixelDecode* decode = nullptr);
    ~PhotoStack();
    int Width() const;
    int Height() const;
    size_t Count() const;
    /// Row alignment that keeps reads efficient (tile height, or 1).
    int RowAlignment() const;
    /// Reads rows [y0, y0+rows) of photo i as interleaved linear RGB into `dest`
    /// (rows·width·3 floats). Grey photos are replicated to RGB.
    void ReadRows(size_t i, int y0, int rows, float* dest);
    /// The decoded value from which photo i's samples count as clipped: its top code (1 for sRGB and
    /// linear 8/16-bit files, the decode's for an OCIO one, the least channel's) less what the
    /// encoding moves clipped values by: 0.93 of it for JPEG (ringing: sRGB code 247), 0.99 for
    /// lossless files; +inf for float files.
    float ClipLevel(size_t i) const;
    /// The colour encoding chosen for photo i ("sRGB" or "linear").
    std::string EncodingName(size_t i) const;

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

}  // namespace screenlit
