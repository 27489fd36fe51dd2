// SPDX-License-Identifier: MIT
// screenlit — interleaved float images and their file I/O (through OpenImageIO).
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace screenlit {

struct Image {
    int width = 0, height = 0, channels = 0;
    std::vector<float> pixels;  ///< row-major, top row first, channels interleaved

    Image() = default;
    Image(int w, int h, int c) : width(w), height(h), channels(c), pixels(size_t(w) * h * c, 0.0f) {}
    float& at(int x, int y, int c) { return pixels[(size_t(y) * width + x) * channels + c]; }
    float at(int x, int y, int c) const { return pixels[(size_t(y) * width + x) * channels + c]; }
};

enum class PixelType { UInt8, UInt16, Half, Float };

/// The sRGB transfer curve (IEC 61966-2-1): encoded 0..1 → linear, and linear → encoded
/// (clamped to 0..1, for 8-bit display files).
float SrgbToLinear(float encoded);
float LinearToSrgb(float linear);

/// Writes an image atomically: to a temporary name beside `path`, renamed at the end.
/// The format follows the extension. Float data is written as-is (no colour
/// transform): callers encode for display first where the file is 8-bit.
void WriteImage(const std::string& path, const Image& img, PixelType type, bool force = true);
/// The same with named channels (e.g. {"Z"}) and string attributes in the header.
void WriteImage(const std::string& path, const Image& img, PixelType type, bool force,
                const std::vector<std::string>& channel_names,
                const std::vector<std::pair<std::string, std::string>>& attributes = {});
/// 8-bit pixels as they are; jpeg_quality > 0: a JPEG at that quality without chroma
/// subsampling (4:4:4: colour edges of maps and derivatives kept), 0: OIIO's defaults.
void WriteImageU8(const std::string& path, int width, int height, int channels,
                  const std::vector<uint8_t>& pixels, int jpeg_quality = 0);
/// A linear image as a camera writes it: sRGB-encoded, clamped, rounded to 8 bits; a `.jpg`
/// path is JPEG-compressed at `jpeg_quality` (1–100; libjpeg's 4:2:0 chroma, as cameras write).
void WriteImageSrgb8(const std::string& path, const Image& img, int jpeg_quality = 92);

/// Reads a whole image as float (no colour conversion). Throws Error naming the file.
Image ReadImage(const std::string& path);

}  // namespace screenlit
