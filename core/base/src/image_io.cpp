// SPDX-License-Identifier: MIT
#include "screenlit/image_io.h"

#include <algorithm>
#include <cerrno>
#include <cmath>

#include <OpenImageIO/imageio.h>

#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace screenlit {

float SrgbToLinear(float v) {
    return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

float LinearToSrgb(float v) {
    v = std::clamp(v, 0.0f, 1.0f);
    return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}


namespace {

OIIO::TypeDesc ToTypeDesc(PixelType t) {
    switch (t) {
    case PixelType::UInt8: return OIIO::TypeDesc::UINT8;
    case PixelType::UInt16: return OIIO::TypeDesc::UINT16;
    case PixelType::Half: return OIIO::TypeDesc::HALF;
    case PixelType::Float: break;
    }
    return OIIO::TypeDesc::FLOAT;
}

void Write(const std::string& path, const OIIO::ImageSpec& spec, OIIO::TypeDesc buftype,
           const void* data, bool force) {
    StagedFile staged(path, force);
    auto out = OIIO::ImageOutput::create(path);
    if (!out)
        throw Error(path + ": no image writer for this file type (" + OIIO::geterror() + ")");
    errno = 0;
    if (!out->open(staged.Path(), spec))
        throw Error(path + ": cannot write image: " + out->geterror() + WriteFailureReason());
    bool ok = out->write_image(buftype, data);
    ok = out->close() && ok;
    if (!ok)
        throw Error(path + ": cannot write image: " + out->geterror() + WriteFailureReason(staged.Path()));
    staged.Commit();
}

}  // namespace

void WriteImage(const std::string& path, const Image& img, PixelType type, bool force) {
    OIIO::ImageSpec spec(img.width, img.height, img.channels, ToTypeDesc(type));
    if (type == PixelType::Float || type == PixelType::Half)
        spec.attribute("compression", "zip");
    Write(path, spec, OIIO::TypeDesc::FLOAT, img.pixels.data(), force);
}

void WriteImage(const std::string& path, const Image& img, PixelType type, bool force,
                const std::vector<std::string>& channel_names,
                const std::vector<std::pair<std::string, std::string>>& attributes) {
    OIIO::ImageSpec spec(img.width, img.height, img.channels, ToTypeDesc(type));
    if (type == PixelType::Float || type == PixelType::Half)
        spec.attribute("compression", "zip");
    if (!channel_names.empty()) {
        if (int(channel_names.size()) != img.channels)
            throw Error(path + ": internal error: channel names do not match the image");
        spec.channelnames = channel_names;
    }
    for (const auto& [k, v] : attributes)
        spec.attribute(k, v);
    Write(path, spec, OIIO::TypeDesc::FLOAT, img.pixels.data(), force);
}

void WriteImageU8(const std::string& path, int width, int height, int channels,
                  const std::vector<uint8_t>& pixels, int jpeg_quality) {
    OIIO::ImageSpec spec(width, height, channels, OIIO::TypeDesc::UINT8);
    if (jpeg_quality > 0) {
        if (jpeg_quality > 100)
            throw Error(path + ": JPEG quality " + std::to_string(jpeg_quality) + " is outside 1..100");
        spec.attribute("Compression", "jpeg:" + std::to_string(jpeg_quality));
        spec.attribute("jpeg:subsampling", "4:4:4");
    }
    Write(path, spec, OIIO::TypeDesc::UINT8, pixels.data(), true);
}

Image ReadImage(const std::string& path) {
    auto in = OIIO::ImageInput::open(path);
    if (!in)
        throw Error(path + ": cannot read image: " + OIIO::geterror());
    const OIIO::ImageSpec& spec = in->spec();
    if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0 || spec.width > 65536 ||
        spec.height > 65536 || spec.nchannels > 64)
        throw Error(path + ": implausible image size");
    Image img(spec.width, spec.height, spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, img.pixels.data()))
        throw Error(path + ": cannot read image: " + in->geterror());
    return img;
}

void WriteImageSrgb8(const std::string& path, const Image& img, int jpeg_quality) {
    std::vector<uint8_t> px(img.pixels.size());
    for (size_t k = 0; k < px.size(); ++k)
        px[k] = uint8_t(std::lround(LinearToSrgb(img.pixels[k]) * 255.0f));
    OIIO::ImageSpec spec(img.width, img.height, img.channels, OIIO::TypeDesc::UINT8);
    const std::string ext = path.size() > 4 ? path.substr(path.size() - 4) : "";
    if (ext == ".jpg" || ext == ".JPG") {
        if (jpeg_quality < 1 || jpeg_quality > 100)
            throw Error(path + ": JPEG quality " + std::to_string(jpeg_quality) + " is outside 1..100");
        spec.attribute("Compression", "jpeg:" + std::to_string(jpeg_quality));
    }
    spec.attribute("oiio:ColorSpace", "sRGB");
    Write(path, spec, OIIO::TypeDesc::UINT8, px.data(), true);
}

}  // namespace screenlit
