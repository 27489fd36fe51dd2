// SPDX-License-Identifier: MIT
#include "screenlit/photo_stack.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <cmath>
#include <limits>
#include <mutex>

#include "jpeg_codec.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"

namespace screenlit {

InputEncoding ParseInputEncoding(const std::string& name) {
    std::string n = name;
    std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (n.empty() || n == "auto") return InputEncoding::Auto;
    if (n == "srgb" || n == "srgb_texture" || n == "srgb_tx") return InputEncoding::SRGB;
    if (n == "linear" || n == "lin_rec709" || n == "scene_linear" || n == "raw") return InputEncoding::Linear;
    throw Error("--input-colorspace: unknown colour space '" + name + "' (known: sRGB, linear)");
}

struct PhotoStack::Impl {
    std::vector<std::string> files;
    std::vector<std::unique_ptr<OIIO::ImageInput>> inputs;
    std::vector<std::unique_ptr<JpegRowReader>> jpegs;  // 8-bit JPEGs read with libjpeg-turbo itself
    std::vector<OIIO::ImageSpec> specs;
    std::vector<bool> srgb;
    std::vector<std::mutex> locks;
    int width = 0, height = 0, align = 1;
    float lut8[256];
    const PixelDecode* decode = nullptr;
    explicit Impl(size_t n) : locks(n) {}
};

PhotoStack::PhotoStack(const std::vector<std::string>& files, InputEncoding enc, const PixelDecode* decode)
    : m(std::make_unique<Impl>(files.size())) {
    m->files = files;
    m->decode = decode;
    if (decode)
        enc = InputEncoding::Linear;  // the raw values, scaled to 0..1, go to the decode
    for (int i = 0; i < 256; ++i)
        m->lut8[i] = SrgbToLinear(i / 255.0f);
    for (size_t i = 0; i < files.size(); ++i) {
        auto in = OIIO::ImageInput::open(files[i]);
        if (!in) {
            std::string e = OIIO::geterror();
            // A file that cannot be opened at all: say why (OIIO's readers each guess a format).
            errno = 0;
            if (std::FILE* f = std::fopen(files[i].c_str(), "rb"))
                std::fclose(f);
            else if (errno != 0)
                throw Error(files[i] + ": cannot open: " + std::strerror(errno));
            throw Error(files[i] + ": cannot read image" + (e.empty() ? "" : ": " + e));
        }
        const OIIO::ImageSpec& s = in->spec();
        if (s.width < 1 || s.height < 1 || s.width > 65536 || s.height > 65536 || s.nchannels < 1 ||
            s.nchannels > 64 || s.depth != 1)
            throw Error(files[i] + ": unsupported image geometry");
        if (i == 0) {
            m->width = s.width;
            m->height = s.height;
        } else if (s.width != m->width || s.height != m->height) {
            throw Error(files[i] + ": size " + std::to_string(s.width) + "x" + std::to_string(s.height) +
                        " differs from the first photo's " + std::to_string(m->width) + "x" +
                        std::to_string(m->height) + " (" + files[0] + ")");
        }
        if (s.tile_width > 0)
            m->align = std::max(m->align, s.tile_height);
        bool is_srgb;
        if (enc == InputEncoding::SRGB)
            is_srgb = true;
        else if (enc == InputEncoding::Linear)
            is_srgb = false;
        else {
            const std::string cs = s.get_string_attribute("oiio:ColorSpace");
            const bool integer = s.format.basetype == OIIO::TypeDesc::UINT8 ||
                                 s.format.basetype == OIIO::TypeDesc::UINT16;
            is_srgb = integer ? !OIIO::Strutil::iequals(cs, "linear") : OIIO::Strutil::iequals(cs, "sRGB");
        }
        m->srgb.push_back(is_srgb);
        // Plain 8-bit JPEGs (the usual photos) are decoded by libjpeg-turbo directly, rows in
        // order with its fast skip: 2.8x faster than OIIO 2.4's reader of the same library.
        std::unique_ptr<JpegRowReader> jpeg;
        if (std::string(in->format_name()) == "jpeg" && s.format.basetype == OIIO::TypeDesc::UINT8 &&
            (s.nchannels == 1 || s.nchannels == 3))
            jpeg = JpegRowReader::Open(files[i], s.width, s.height);
        m->specs.push_back(s);
        if (jpeg)
            in.reset();  // its decoder's buffers are not needed
        m->jpegs.push_back(std::move(jpeg));
        m->inputs.push_back(std::move(in));
    }
}

PhotoStack::~PhotoStack() = default;
int PhotoStack::Width() const { return m->width; }
int PhotoStack::Height() const { return m->height; }
size_t PhotoStack::Count() const { return m->files.size(); }
int PhotoStack::RowAlignment() const { return m->align; }

float PhotoStack::ClipLevel(size_t i) const {
    // The value from which a sample counts as clipped.
    const OIIO::TypeDesc::BASETYPE t = OIIO::TypeDesc::BASETYPE(m->specs[i].format.basetype);
    if (t != OIIO::TypeDesc::UINT8 && t != OIIO::TypeDesc::UINT16)
        return std::numeric_limits<float>::infinity();
    // JPEG's ringing leaves clipped highlights a few codes below the top (sRGB 255 -> 247 is 0.93
    // linear); lossless files keep them within a code.
    const float below = m->jpegs[i] || OIIO::Strutil::iequals(m->specs[i].get_string_attribute("oiio:Compression"), "jpeg") ||
                                OIIO::Strutil::iends_with(m->files[i], ".jpg") || OIIO::Strutil::iends_with(m->files[i], ".jpeg")
                            ? 0.93f
                            : 0.99f;
    if (!m->decode)
        return below;  // sRGB and linear both decode the top code to 1
    float rgb[3] = {below, below, below};
    m->decode->Apply(rgb, 1);
    const float v = std::min({rgb[0], rgb[1], rgb[2]});
    return std::isfinite(v) && v > 0.0f ? v : std::numeric_limits<float>::infinity();
}
std::string PhotoStack::EncodingName(size_t i) const {
    return m->decode ? m->decode->Name() : m->srgb[i] ? "sRGB" : "linear";
}

void PhotoStack::ReadRows(size_t i, int y0, int rows, float* dest) {
    std::lock_guard<std::mutex> lock(m->locks[i]);
    const OIIO::ImageSpec& s = m->specs[i];
    const int nch = std::min(s.nchannels, 3);
    const int W = m->width;
    const size_t npx = size_t(W) * rows;
    const bool srgb = m->srgb[i];
    // 8-bit photos (the usual JPEG) are read natively and decoded through a 256-entry
    // table: no float conversion pass inside OIIO.
    const bool u8 = s.format.basetype == OIIO::TypeDesc::UINT8;
    const OIIO::TypeDesc rtype = u8 ? OIIO::TypeDesc::UINT8 : OIIO::TypeFloat;
    // Reused across calls: a fresh multi-megabyte buffer per call costs page faults.
    static thread_local std::vector<unsigned char> buf;
    buf.resize(npx * nch * rtype.size());
    // Scanline reads with conversion crash OIIO 2.4 on tiled files: use read_tiles there.
    const int ch0 = 0, ch1 = nch;
    if (m->jpegs[i]) {
        m->jpegs[i]->ReadRows(y0, rows, buf.data());
    } else {
        OIIO::ImageInput& in = *m->inputs[i];
        bool ok;
        if (s.tile_width > 0)
            ok = in.read_tiles(0, 0, 0, W, y0 + s.y, y0 + s.y + rows, 0, 1, ch0, ch1, rtype, buf.data());
        else
            ok = in.read_scanlines(0, 0, y0 + s.y, y0 + s.y + rows, 0, ch0, ch1, rtype, buf.data());
        if (!ok)
            throw Error(m->files[i] + ": cannot read rows " + std::to_string(y0) + "-" + std::to_string(y0 + rows - 1) +
                        ": " + in.geterror());
    }
    const PixelDecode* dec = m->decode;
    if (u8 && dec && dec->Table8(0)) {  // a per-channel decode: exact tables
        const float* t[3] = {dec->Table8(0), dec->Table8(1), dec->Table8(2)};
        const unsigned char* b = buf.data();
        for (size_t p = 0; p < npx; ++p)
            for (int c = 0; c < 3; ++c)
                dest[p * 3 + c] = t[c][b[p * nch + std::min(c, nch - 1)]];
        return;
    }
    if (u8) {
        float lut[256];
        for (int k = 0; k < 256; ++k)
            lut[k] = srgb ? m->lut8[k] : k / 255.0f;
        const unsigned char* b = buf.data();
        if (nch == 3) {
            for (size_t k = 0; k < npx * 3; ++k)
                dest[k] = lut[b[k]];
        } else {
            for (size_t p = 0; p < npx; ++p)
                for (int c = 0; c < 3; ++c)
                    dest[p * 3 + c] = lut[b[p * nch + std::min(c, nch - 1)]];
        }
        if (dec)
            dec->Apply(dest, npx);
        return;
    }
    const float* f = reinterpret_cast<const float*>(buf.data());
    for (size_t p = 0; p < npx; ++p)
        for (int c = 0; c < 3; ++c) {
            float v = f[p * nch + std::min(c, nch - 1)];
            if (!std::isfinite(v))
                throw Error(m->files[i] + ": " + (std::isnan(v) ? "NaN" : "infinite") + " pixel value at x=" +
                            std::to_string(p % size_t(W)) + ", y=" + std::to_string(y0 + p / W) +
                            " (the fit needs finite values: repair or mask the photo)");
            dest[p * 3 + c] = srgb ? SrgbToLinear(v) : v;
        }
    if (dec)
        dec->Apply(dest, npx);
}

}  // namespace screenlit
