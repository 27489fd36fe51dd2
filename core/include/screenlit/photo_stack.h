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

class PhotoStack {
public:
    /// Opens every file; all must share one size (Error naming the first that does not).
    PhotoStack(const std::vector<std::string>& files, InputEncoding enc);
    ~PhotoStack();
    int Width() const;
    int Height() const;
    size_t Count() const;
    /// Row alignment that keeps reads efficient (tile height, or 1).
    int RowAlignment() const;
    /// Reads rows [y0, y0+rows) of photo i as interleaved linear RGB into `dest`
    /// (rows·width·3 floats). Grey photos are replicated to RGB.
    void ReadRows(size_t i, int y0, int rows, float* dest);
    /// The colour encoding chosen for photo i ("sRGB" or "linear").
    std::string EncodingName(size_t i) const;

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

}  // namespace screenlit
