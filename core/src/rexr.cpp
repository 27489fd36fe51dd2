// SPDX-License-Identifier: MIT
#include "screenlit/rexr.h"

#include <ImfChannelList.h>
#include <ImfChromaticities.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfFloatAttribute.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfOutputFile.h>
#include <ImfStandardAttributes.h>
#include <ImfStringAttribute.h>
#include <ImfVecAttribute.h>
#include <Imath/half.h>

#include <ImfThreading.h>

#include <algorithm>
#include <cmath>
#include <thread>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "screenlit/error.h"
#include "screenlit/light_set.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

const char* const kRGB[3] = {"R", "G", "B"};
const char* const kXYZ[3] = {"X", "Y", "Z"};

std::string CoeffChannel(int k, int c) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "hsh.c%02d.%s", k, kRGB[c]);
    return buf;
}

// Slice for rows [y0, ...) of a planar float array covering those rows.
Imf::Slice PlaneSlice(const float* plane, int y0, int width) {
    char* base = (char*)(plane) - (ptrdiff_t(y0) * width) * ptrdiff_t(sizeof(float));
    return Imf::Slice(Imf::FLOAT, base, sizeof(float), sizeof(float) * size_t(width));
}

template <class F>
void ForEachChannel(int terms, F&& f) {
    // f(name, plane kind, index): kind 0 coeff (index = k*3+c), 1 normal, 2 albedo, 3 preview.
    for (int c = 0; c < 3; ++c)
        f(std::string(kRGB[c]), 3, c);
    for (int k = 0; k < terms; ++k)
        for (int c = 0; c < 3; ++c)
            f(CoeffChannel(k, c), 0, k * 3 + c);
    for (int a = 0; a < 3; ++a)
        f(std::string("N.") + kXYZ[a], 1, a);
    for (int c = 0; c < 3; ++c)
        f(std::string("albedo.") + kRGB[c], 2, c);
}

const float* PlaneOf(const RexrBand& b, int kind, int index) {
    const size_t n = b.Pixels();
    switch (kind) {
    case 0: return &b.coeff[size_t(index) * n];
    case 1: return &b.normal[size_t(index) * n];
    case 2: return &b.albedo[size_t(index) * n];
    default: return &b.preview[size_t(index) * n];
    }
}

}  // namespace

void RexrBand::Resize(int y0_, int rows_, int width_, int terms_) {
    y0 = y0_;
    rows = rows_;
    width = width_;
    terms = terms_;
    const size_t n = Pixels();
    coeff.resize(n * 3 * size_t(terms));
    normal.resize(n * 3);
    albedo.resize(n * 3);
    preview.resize(n * 3);
}

bool IsExrFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char m[4] = {0, 0, 0, 0};
    in.read(reinterpret_cast<char*>(m), 4);
    return in.gcount() == 4 && m[0] == 0x76 && m[1] == 0x2f && m[2] == 0x31 && m[3] == 0x01;
}

// ---------------------------------------------------------------------------------

struct RexrWriter::Impl {
    std::string path;
    RexrHeader header;
    StagedFile staged;
    std::unique_ptr<Imf::OutputFile> file;
    int next_row = 0;
    double rmse = 0.0;
    std::vector<std::vector<Imath::half>> halves;
    Impl(const std::string& p, const RexrHeader& h, bool force) : path(p), header(h), staged(p, force) {}
};

RexrWriter::RexrWriter(const std::string& path, const RexrHeader& h, bool force)
    : m(std::make_unique<Impl>(path, h, force)) {
    Imf::Header hdr(h.width, h.height);
    // PIZ (wavelet + Huffman, lossless): on a 12 MP order-2 fit it writes 1.4x faster than
    // ZIP at deflate level 1 (25.6 s vs 36.0 s for the whole fit), reads as fast (6.5 s vs
    // 6.2 s to relight), and is 6 % larger (676 vs 639 MB). Measured in docs/format.md.
    hdr.compression() = Imf::PIZ_COMPRESSION;
    const Imf::PixelType ct = h.float_coefficients ? Imf::FLOAT : Imf::HALF;
    ForEachChannel(h.Terms(), [&](const std::string& name, int kind, int) {
        hdr.channels().insert(name, Imf::Channel(kind == 0 ? ct : Imf::HALF));
    });
    hdr.insert("screenlit:version", Imf::IntAttribute(kRexrVersion));
    hdr.insert("screenlit:basis", Imf::StringAttribute(h.basis));
    hdr.insert("screenlit:order", Imf::IntAttribute(h.order));
    auto flat = [](const std::vector<Vec3>& v) {  // x0 y0 z0 x1 …, as the header stores vectors
        std::vector<float> f;
        for (const Vec3& d : v)
            f.insert(f.end(), {float(d.x), float(d.y), float(d.z)});
        return Imf::FloatVectorAttribute(f);
    };
    hdr.insert("screenlit:lightDirections", flat(h.light_directions));
    hdr.insert("screenlit:sampledRegion", Imf::StringAttribute(h.sampled_hull.empty() ? "cone" : "hull"));
    if (!h.sampled_hull.empty())
        hdr.insert("screenlit:sampledHull", flat(h.sampled_hull));
    hdr.insert("screenlit:sampledConeDeg", Imf::FloatAttribute(float(h.sampled_cone_deg)));
    hdr.insert("screenlit:blendWidthDeg", Imf::FloatAttribute(float(h.blend_width_deg)));
    hdr.insert("screenlit:defaultLight",
               Imf::V3fAttribute(Imath::V3f(float(h.default_light.x), float(h.default_light.y), float(h.default_light.z))));
    hdr.insert("screenlit:fitRMSE", Imf::FloatAttribute(float(h.fit_rmse)));
    hdr.insert("screenlit:regularization", Imf::FloatAttribute(float(h.regularization)));
    hdr.insert("screenlit:lambertPrior", Imf::FloatAttribute(float(h.lambert_prior)));
    if (!h.height_grid_mm.empty()) {
        hdr.insert("screenlit:heightGridSize", Imf::V2iAttribute(Imath::V2i(h.height_grid_w, h.height_grid_h)));
        hdr.insert("screenlit:heightGridMm", Imf::FloatVectorAttribute(h.height_grid_mm));
    }
    hdr.insert("screenlit:colorSpace", Imf::StringAttribute(h.color_space));
    hdr.insert("oiio:ColorSpace", Imf::StringAttribute(h.color_space));
    if (!h.input_colorspace.empty())
        hdr.insert("screenlit:inputColorSpace", Imf::StringAttribute(h.input_colorspace));
    Imf::addChromaticities(hdr, Imf::Chromaticities());  // Rec.709 primaries, D65
    try {
        // Compress on all cores (OpenEXR's own thread pool).
        if (Imf::globalThreadCount() == 0)
            Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
        m->file = std::make_unique<Imf::OutputFile>(m->staged.Path().c_str(), hdr);
    } catch (const std::exception& e) {
        throw Error(path + ": cannot write: " + e.what());
    }
}

RexrWriter::~RexrWriter() = default;

void RexrWriter::WriteBand(const RexrBand& b) {
    if (b.y0 != m->next_row || b.width != m->header.width || b.terms != m->header.Terms())
        throw Error(m->path + ": internal error: bands out of order");
    // OpenEXR does not convert float → half on write: convert the half planes here.
    Imf::FrameBuffer fb;
    const size_t n = b.Pixels();
    std::vector<std::vector<Imath::half>>& halves = m->halves;  // reused across bands
    halves.resize(size_t(b.terms) * 3 + 9);
    size_t nh = 0;
    ForEachChannel(b.terms, [&](const std::string& name, int kind, int index) {
        const float* plane = PlaneOf(b, kind, index);
        if (kind == 0 && m->header.float_coefficients) {
            fb.insert(name, PlaneSlice(plane, b.y0, b.width));
            return;
        }
        std::vector<Imath::half>& hv = halves[nh++];
        hv.assign(plane, plane + n);  // float → half per element
        char* base = (char*)(hv.data()) - (ptrdiff_t(b.y0) * b.width) * ptrdiff_t(sizeof(Imath::half));
        fb.insert(name, Imf::Slice(Imf::HALF, base, sizeof(Imath::half), sizeof(Imath::half) * size_t(b.width)));
    });
    try {
        m->file->setFrameBuffer(fb);
        m->file->writePixels(b.rows);
    } catch (const std::exception& e) {
        throw Error(m->path + ": cannot write: " + e.what());
    }
    m->next_row += b.rows;
}

void RexrWriter::Finish() {
    if (m->next_row != m->header.height)
        throw Error(m->path + ": internal error: not all rows written");
    m->file.reset();  // flushes and closes
    // Patch the 4-byte value of "screenlit:fitRMSE\0float\0<int32 4><float>" in place.
    {
        std::fstream f(m->staged.Path(), std::ios::in | std::ios::out | std::ios::binary);
        std::string head(size_t(1) << 20, '\0');
        f.read(&head[0], std::streamsize(head.size()));
        head.resize(size_t(f.gcount()));
        const std::string key = std::string("screenlit:fitRMSE") + '\0' + "float" + '\0' + std::string("\x04\0\0\0", 4);
        const size_t at = head.find(key);
        if (at == std::string::npos)
            throw Error(m->path + ": internal error: fitRMSE attribute not found");
        const float v = float(m->rmse);
        f.clear();
        f.seekp(std::streamoff(at + key.size()));
        f.write(reinterpret_cast<const char*>(&v), 4);  // EXR is little-endian, as is x86
        f.close();
        if (!f)
            throw Error(m->path + ": cannot write");
    }
    m->staged.Commit();
}

void RexrWriter::SetFitRmse(double rmse) { m->rmse = rmse; }


// ---------------------------------------------------------------------------------

struct RexrReader::Impl {
    std::string path;
    RexrHeader header;
    std::unique_ptr<Imf::InputFile> file;
};

namespace {

template <class A>
const A* Find(const Imf::Header& h, const char* name, const std::string& path, bool required = true) {
    const A* a = h.findTypedAttribute<A>(name);
    if (!a && required) {
        if (!h.findTypedAttribute<Imf::IntAttribute>("screenlit:version"))
            throw Error(path + ": not a screenlit relightable EXR (no screenlit:version attribute)");
        throw Error(path + ": missing or mistyped header attribute " + name);
    }
    return a;
}

double CheckRange(double v, double lo, double hi, const std::string& path, const char* name) {
    if (!std::isfinite(v) || v < lo || v > hi) {
        char buf[160];
        std::snprintf(buf, sizeof buf, ": %s: %g out of range [%g, %g]", name, v, lo, hi);
        throw Error(path + buf);
    }
    return v;
}

// Reads the first header's attribute list with nothing but bounded reads and seeks, and
// checks the data window before OpenEXR sees the file: OpenEXR sizes its chunk-offset table
// and line buffers from it while opening (8 MB for a 307-byte file claiming 10^6 x 10^6
// pixels; hundreds of MB for a tiny file claiming 65536 pixels wide), and that must not
// happen for a file that cannot hold what it claims. The bound: no EXR compression stores
// more than 4096 bytes of pixels per byte of file (zlib's deflate, under ZIP, PIZ's Huffman
// stage and DWA, stops near 1032:1; RLE at 64:1), plus 1 MiB of slack.
constexpr int64_t kMaxExrExpansion = 4096;

void CheckExrHeaderBeforeOpening(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    in.seekg(0, std::ios::end);
    const int64_t file_size = int64_t(in.tellg());
    in.seekg(0);
    unsigned char v[8];
    if (!in.read(reinterpret_cast<char*>(v), 8))
        throw Error(path + ": corrupt EXR: the header is cut short");
    // The version field: the format version in the low byte, flags above (bit 9 tiled,
    // 10 long names, 11 deep data, 12 multi-part).
    const uint32_t flags = uint32_t(v[5]) << 8 | uint32_t(v[6]) << 16 | uint32_t(v[7]) << 24;
    if (v[4] != 2)
        throw Error(path + ": corrupt EXR: file format version " + std::to_string(v[4]) + " (OpenEXR writes 2)");
    if (flags & 0x1800)  // bit 11 deep data, bit 12 multi-part
        throw Error(path + ": a multi-part or deep EXR, not a .rexr (one scanline or tiled part)");
    const size_t max_name = (flags & 0x400) ? 255 : 31;
    auto read_string = [&](const char* what) {
        std::string str;
        for (char c; in.get(c) && c != 0;) {
            if (str.size() >= max_name)
                throw Error(path + ": corrupt EXR: an attribute " + what + " longer than " +
                            std::to_string(max_name) + " characters");
            str.push_back(c);
        }
        if (!in)
            throw Error(path + ": corrupt EXR: the header is cut short");
        return str;
    };
    int64_t width = 0, height = 0, bytes_per_pixel = 0;
    auto u32 = [](const unsigned char* r) {
        return uint32_t(r[0]) | uint32_t(r[1]) << 8 | uint32_t(r[2]) << 16 | uint32_t(r[3]) << 24;
    };
    for (int count = 0;; ++count) {
        if (count > 100000)
            throw Error(path + ": corrupt EXR: more than 100000 header attributes");
        const std::string name = read_string("name");
        if (name.empty()) {
            // End of the header (a missing data window is OpenEXR's error to report).
            const int64_t pixel_bytes = width * height * bytes_per_pixel;  // ≤ 2^16 · 2^16 · 4 · 4097
            if (pixel_bytes > kMaxExrExpansion * file_size + (int64_t(1) << 20))
                throw Error(path + ": corrupt EXR: claims " + std::to_string(width) + "x" + std::to_string(height) +
                            " pixels of " + std::to_string(bytes_per_pixel) + " bytes, more than a file of " +
                            std::to_string(file_size) + " bytes can hold");
            return;
        }
        const std::string type = read_string("type");
        unsigned char sz[4];
        if (!in.read(reinterpret_cast<char*>(sz), 4))
            throw Error(path + ": corrupt EXR: the header is cut short");
        const int64_t size = int32_t(uint32_t(sz[0]) | uint32_t(sz[1]) << 8 | uint32_t(sz[2]) << 16 | uint32_t(sz[3]) << 24);
        if (size < 0 || size > file_size - int64_t(in.tellg()))
            throw Error(path + ": corrupt EXR: attribute " + name + " claims " + std::to_string(size) +
                        " bytes, more than the file holds");
        // OpenEXR reads a value of a fixed-size type by its type, whatever the size field
        // says, and a channel list or preview by its contents: a size that disagrees puts
        // OpenEXR's parse out of step with the file (the fuzzer found a 5 KB file whose
        // misread header made it allocate 2 GB). Sizes must agree, as OpenEXR writes them.
        static const std::pair<const char*, int> kFixedSizes[] = {
            {"box2i", 16}, {"box2f", 16}, {"int", 4},   {"float", 4},      {"double", 8},    {"v2i", 8},
            {"v2f", 8},    {"v2d", 16},   {"v3i", 12},  {"v3f", 12},       {"v3d", 24},      {"compression", 1},
            {"lineOrder", 1}, {"envmap", 1}, {"deepImageState", 1}, {"chromaticities", 32}, {"tiledesc", 9},
            {"rational", 8},  {"timecode", 8}, {"keycode", 28}, {"m33f", 36}, {"m33d", 72}, {"m44f", 64}, {"m44d", 128}};
        for (const auto& [t, n] : kFixedSizes)
            if (type == t && size != n)
                throw Error(path + ": corrupt EXR: attribute " + name + " (" + type + ") has " + std::to_string(size) +
                            " bytes, not " + std::to_string(n));
        if (type == "idmanifest")  // zlib-compressed, sized by its own field: never in a .rexr
            throw Error(path + ": corrupt EXR: unexpected attribute " + name + " of type idmanifest");
        if (type == "preview") {
            unsigned char raw[8];
            if (size < 8 || !in.read(reinterpret_cast<char*>(raw), 8) ||
                uint64_t(size) != 8 + 4 * uint64_t(u32(raw)) * u32(raw + 4))
                throw Error(path + ": corrupt EXR: preview image size disagrees with its attribute's " +
                            std::to_string(size) + " bytes");
            in.seekg(size - 8, std::ios::cur);
            continue;
        }
        if (type == "chlist") {
            // name\0 (1..max_name), int32 pixel type (0 uint, 1 half, 2 float), uint8 pLinear,
            // 3 reserved, int32 x and y sampling; then an empty name, the attribute's last byte.
            if (size > 64 * 1024)
                throw Error(path + ": corrupt EXR: a channel list of " + std::to_string(size) + " bytes");
            std::vector<unsigned char> list(size_t(size), 0);
            in.read(reinterpret_cast<char*>(list.data()), size);
            size_t at = 0;
            int64_t bpp = 0;
            bool ok = size > 0;
            while (ok && at < list.size() && list[at] != 0) {
                const size_t start = at;
                while (at < list.size() && list[at] != 0)
                    ++at;
                if (at - start > max_name || at + 17 > list.size() || u32(&list[at + 1]) > 2) {
                    ok = false;
                    break;
                }
                bpp += u32(&list[at + 1]) == 1 ? 2 : 4;
                at += 17;
            }
            if (!ok || at != list.size() - 1)
                throw Error(path + ": corrupt EXR: malformed channel list " + name);
            if (name == "channels")
                bytes_per_pixel = bpp;
            continue;
        }
        if (name == "dataWindow" && type == "box2i") {
            int32_t b[4];
            unsigned char raw[16];
            in.read(reinterpret_cast<char*>(raw), 16);
            for (int k = 0; k < 4; ++k)
                b[k] = int32_t(u32(raw + 4 * k));
            const int64_t w = int64_t(b[2]) - b[0] + 1, h = int64_t(b[3]) - b[1] + 1;
            if (w < 1 || h < 1 || w > kRexrMaxDimension || h > kRexrMaxDimension)
                throw Error(path + ": image size " + std::to_string(w) + "x" + std::to_string(h) +
                            " out of range (1.." + std::to_string(kRexrMaxDimension) + " per side)");
            width = w;
            height = h;
            continue;
        }
        if (name == "tiles" && type == "tiledesc") {
            unsigned char raw[9];
            in.read(reinterpret_cast<char*>(raw), 9);
            const uint32_t tx = u32(raw), ty = u32(raw + 4);
            if (tx < 1 || ty < 1 || tx > uint32_t(kRexrMaxDimension) || ty > uint32_t(kRexrMaxDimension) ||
                uint64_t(tx) * ty > (uint64_t(1) << 24))
                throw Error(path + ": tile size " + std::to_string(tx) + "x" + std::to_string(ty) +
                            " out of range (at most " + std::to_string(kRexrMaxDimension) + " per side, 2^24 pixels)");
            continue;
        }
        in.seekg(size, std::ios::cur);
    }
}

}  // namespace

RexrReader::RexrReader(const std::string& path) : m(std::make_unique<Impl>()) {
    m->path = path;
    if (!IsExrFile(path)) {
        std::ifstream in(path, std::ios::binary);
        throw Error(path + (in ? ": not an OpenEXR file (no EXR magic number)" : ": cannot open file"));
    }
    CheckExrHeaderBeforeOpening(path);
    try {
        // Decompress on all cores, unless the host program (e.g. OIIO) has set a count.
        if (Imf::globalThreadCount() == 0)
            Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
        m->file = std::make_unique<Imf::InputFile>(path.c_str());
    } catch (const std::exception& e) {
        throw Error(path + ": corrupt EXR: " + e.what());
    }
    const Imf::Header& h = m->file->header();
    RexrHeader& H = m->header;
    const Imath::Box2i dw = h.dataWindow();
    const int64_t w = int64_t(dw.max.x) - dw.min.x + 1, hh = int64_t(dw.max.y) - dw.min.y + 1;
    if (w < 1 || hh < 1 || w > kRexrMaxDimension || hh > kRexrMaxDimension)
        throw Error(path + ": image size " + std::to_string(w) + "x" + std::to_string(hh) + " out of range");
    if (dw.min.x != 0 || dw.min.y != 0)
        throw Error(path + ": data window must start at 0,0");
    H.width = int(w);
    H.height = int(hh);
    const int version = Find<Imf::IntAttribute>(h, "screenlit:version", path)->value();
    if (version < 1 || version > kRexrVersion)
        throw Error(path + ": screenlit:version " + std::to_string(version) + " is not supported (this reader knows 1)");
    H.basis = Find<Imf::StringAttribute>(h, "screenlit:basis", path)->value();
    if (H.basis != "hsh-rti")
        throw Error(path + ": screenlit:basis '" + H.basis + "' is not supported (hsh-rti)");
    H.order = int(CheckRange(Find<Imf::IntAttribute>(h, "screenlit:order", path)->value(), 1, 5, path, "screenlit:order"));
    const auto& dirs = Find<Imf::FloatVectorAttribute>(h, "screenlit:lightDirections", path)->value();
    if (dirs.size() % 3 != 0 || dirs.size() / 3 > kMaxLights)
        throw Error(path + ": screenlit:lightDirections: length " + std::to_string(dirs.size()) +
                    " is not 3 x (1.." + std::to_string(kMaxLights) + ")");
    for (size_t i = 0; i + 2 < dirs.size(); i += 3)
        H.light_directions.push_back(Vec3(dirs[i], dirs[i + 1], dirs[i + 2]));
    const std::string region = Find<Imf::StringAttribute>(h, "screenlit:sampledRegion", path)->value();
    if (region == "hull") {
        const auto& hull = Find<Imf::FloatVectorAttribute>(h, "screenlit:sampledHull", path)->value();
        if (hull.empty() || hull.size() % 3 != 0 || hull.size() / 3 > kMaxLights)
            throw Error(path + ": screenlit:sampledHull: length " + std::to_string(hull.size()) +
                        " is not 3 x (1.." + std::to_string(kMaxLights) + ")");
        for (size_t i = 0; i + 2 < hull.size(); i += 3) {
            const Vec3 v(hull[i], hull[i + 1], hull[i + 2]);
            if (!IsFinite(v) || std::fabs(Length(v) - 1.0) > 1e-3)
                throw Error(path + ": screenlit:sampledHull: vertex " + std::to_string(i / 3) + " is not a unit vector");
            H.sampled_hull.push_back(Normalize(v));
        }
    } else if (region != "cone") {
        throw Error(path + ": screenlit:sampledRegion '" + region + "' is not supported (cone, hull)");
    }
    H.sampled_cone_deg = CheckRange(Find<Imf::FloatAttribute>(h, "screenlit:sampledConeDeg", path)->value(), 0, 90, path,
                                    "screenlit:sampledConeDeg");
    H.blend_width_deg = CheckRange(Find<Imf::FloatAttribute>(h, "screenlit:blendWidthDeg", path)->value(), 0, 90, path,
                                   "screenlit:blendWidthDeg");
    const Imath::V3f dl = Find<Imf::V3fAttribute>(h, "screenlit:defaultLight", path)->value();
    H.default_light = Vec3(dl.x, dl.y, dl.z);
    if (!IsFinite(H.default_light) || Length(H.default_light) < 1e-6)
        throw Error(path + ": screenlit:defaultLight is not a valid direction");
    H.default_light = Normalize(H.default_light);
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:fitRMSE", path, false))
        H.fit_rmse = a->value();
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:regularization", path, false))
        H.regularization = a->value();
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:lambertPrior", path, false))
        H.lambert_prior = a->value();
    if (auto a = Find<Imf::V2iAttribute>(h, "screenlit:heightGridSize", path, false)) {
        const Imath::V2i g = a->value();
        if (g.x < 1 || g.y < 1 || g.x > kRexrMaxHeightGrid || g.y > kRexrMaxHeightGrid)
            throw Error(path + ": screenlit:heightGridSize " + std::to_string(g.x) + "x" + std::to_string(g.y) +
                        " is outside 1.." + std::to_string(kRexrMaxHeightGrid));
        const auto& v = Find<Imf::FloatVectorAttribute>(h, "screenlit:heightGridMm", path)->value();
        if (v.size() != size_t(g.x) * size_t(g.y))
            throw Error(path + ": screenlit:heightGridMm: " + std::to_string(v.size()) + " values for a " +
                        std::to_string(g.x) + "x" + std::to_string(g.y) + " grid");
        for (float z : v)
            if (!std::isfinite(z) || std::fabs(z) > 1e4f)
                throw Error(path + ": screenlit:heightGridMm: a height is not a finite value within 10 m");
        H.height_grid_w = g.x;
        H.height_grid_h = g.y;
        H.height_grid_mm = v;
    }
    if (auto a = Find<Imf::StringAttribute>(h, "screenlit:colorSpace", path, false))
        H.color_space = a->value();
    if (auto a = Find<Imf::StringAttribute>(h, "screenlit:inputColorSpace", path, false))
        H.input_colorspace = a->value().substr(0, 4096);
    // Every channel the layout needs must be present.
    bool all_float = true;
    ForEachChannel(H.Terms(), [&](const std::string& name, int kind, int) {
        const Imf::Channel* ch = h.channels().findChannel(name);
        if (!ch)
            throw Error(path + ": missing channel " + name);
        if (kind == 0 && ch->type != Imf::FLOAT)
            all_float = false;
    });
    H.float_coefficients = all_float;
}

RexrReader::~RexrReader() = default;

const RexrHeader& RexrReader::Header() const { return m->header; }

void RexrReader::ReadBand(int y0, int rows, RexrBand& b) {
    const RexrHeader& H = m->header;
    if (y0 < 0 || rows < 1 || y0 + rows > H.height)
        throw Error(m->path + ": rows out of range");
    b.Resize(y0, rows, H.width, H.Terms());
    Imf::FrameBuffer fb;
    ForEachChannel(H.Terms(), [&](const std::string& name, int kind, int index) {
        fb.insert(name, PlaneSlice(PlaneOf(b, kind, index), y0, H.width));
    });
    try {
        m->file->setFrameBuffer(fb);
        m->file->readPixels(y0, y0 + rows - 1);
    } catch (const std::exception& e) {
        throw Error(m->path + ": corrupt or truncated pixel data: " + e.what());
    }
}

}  // namespace screenlit
