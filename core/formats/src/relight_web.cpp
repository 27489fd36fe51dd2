// SPDX-License-Identifier: MIT
// relight's web format (info.json + plane_N.jpg): the reader and the writer.
#include "legacy_io.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "compact_basis.h"
#include "jpeg_codec.h"
#include "json_reader.h"
#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/ptm_jpeg.h"
#include "screenlit/relight.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace fs = std::filesystem;
using namespace legacy_io;

namespace legacy_io {

namespace {

const uint8_t kZeroByte = 0;

// A plane that is the constant v everywhere.
PlaneRef Constant(float v) {
    PlaneRef p;
    p.origin = &kZeroByte;
    p.px_stride = 0;
    p.row_stride = 0;
    p.mul = 0.0f;
    p.add = v;
    return p;
}

// s · p + offset.
PlaneRef Scaled(PlaneRef p, float s, float offset = 0.0f) {
    p.mul *= s;
    p.add = p.add * s + offset;
    return p;
}

std::string Lower(std::string s) {
    for (char& c : s)
        c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// What the folder's values are. relight converts sRGB photos to linear RGB before it fits and
// then writes "colorprofile" ("RGB": linear, sRGB's primaries); folders without the key hold
// display-encoded values, as the RTI tools have always fitted them from JPEGs.
std::string ColourSpaceOf(const JsonReader& J) {
    if (!J.Has("colorprofile"))
        return "sRGB";
    const std::string v = Lower(J.At("colorprofile").String());
    if (v == "rgb" || v == "linear" || v == "linear rgb" || v == "linear srgb")
        return "lin_rec709";
    if (v.rfind("srgb", 0) == 0)
        return "sRGB";
    J.At("colorprofile").Fail("'" + v + "' is not a profile screenlit reads (RGB or linear RGB: linear; sRGB: display-encoded)");
}

// An attribute of a .dzi's XML (`<Image TileSize="254" Overlap="1" Format="jpg"><Size Width=… Height=…/>`).
std::string XmlAttribute(const std::string& xml, const std::string& key, const std::string& path) {
    const std::string k = key + "=\"";
    const size_t a = xml.find(k);
    const size_t b = a == std::string::npos ? a : xml.find('"', a + k.size());
    if (b == std::string::npos)
        throw Error(path + ": no " + key + " attribute (not a Deep Zoom descriptor)");
    return xml.substr(a + k.size(), b - a - k.size());
}

// plane_f's Deep Zoom pyramid (plane_f.dzi + plane_f_files/LEVEL/COL_ROW.jpg), its full level
// assembled into one W × H × 3 image: each tile holds its cell plus `overlap` pixels of its
// neighbours' on the sides that have one.
std::vector<uint8_t> ReadDeepZoomPlane(const fs::path& dzi, int W, int H) {
    const std::string name = dzi.string();
    const std::vector<uint8_t> bytes = ReadFileBytes(name, 1 << 20);
    const std::string xml(bytes.begin(), bytes.end());
    const int tile = int(ParseInt(XmlAttribute(xml, "TileSize", name), 1, 65536, name, "TileSize"));
    const int overlap = int(ParseInt(XmlAttribute(xml, "Overlap", name), 0, tile, name, "Overlap"));
    const std::string fmt = Lower(XmlAttribute(xml, "Format", name));
    if (fmt != "jpg" && fmt != "jpeg")
        throw Error(name + ": tiles in '" + fmt + "' are not supported (jpg)");
    const long dw = ParseInt(XmlAttribute(xml, "Width", name), 1, kRtiMaxDimension, name, "Width");
    const long dh = ParseInt(XmlAttribute(xml, "Height", name), 1, kRtiMaxDimension, name, "Height");
    if (dw != W || dh != H)
        throw Error(name + ": " + std::to_string(dw) + " x " + std::to_string(dh) + " is not info.json's " +
                    std::to_string(W) + " x " + std::to_string(H));
    int level = 0;  // the full level: ceil(log2(max(W, H)))
    while ((int64_t(1) << level) < std::max(W, H))
        ++level;
    const fs::path tiles = dzi.parent_path() / (dzi.stem().string() + "_files") / std::to_string(level);
    std::vector<uint8_t> img(size_t(W) * size_t(H) * 3);
    for (int ty = 0; ty * int64_t(tile) < H; ++ty)
        for (int tx = 0; tx * int64_t(tile) < W; ++tx) {
            const int x0 = tx * tile, y0 = ty * tile, ox = tx ? overlap : 0, oy = ty ? overlap : 0;
            const int tw = int(std::min<int64_t>(W, int64_t(x0) + tile + overlap) - (x0 - ox));
            const int th = int(std::min<int64_t>(H, int64_t(y0) + tile + overlap) - (y0 - oy));
            const std::string path = (tiles / (std::to_string(tx) + "_" + std::to_string(ty) + ".jpg")).string();
            const std::vector<uint8_t> jpg = ReadFileBytes(path, 1u << 28);
            const std::vector<uint8_t> px = DecodeJpeg(jpg.data(), jpg.size(), tw, th, 3, path);
            const int cw = std::min(tile, W - x0), ch = std::min(tile, H - y0);
            for (int y = 0; y < ch; ++y)
                std::memcpy(&img[(size_t(y0 + y) * W + x0) * 3], &px[(size_t(y + oy) * tw + ox) * 3], size_t(cw) * 3);
        }
    return img;
}

// Plane image f (three coefficient planes): plane_f.jpg, or else its Deep Zoom pyramid.
std::vector<uint8_t> ReadPlaneImage(const fs::path& dir, int f, int W, int H) {
    const fs::path flat = dir / ("plane_" + std::to_string(f) + ".jpg");
    const fs::path dzi = dir / ("plane_" + std::to_string(f) + ".dzi");
    std::error_code ec;
    if (!fs::exists(flat, ec) && fs::exists(dzi, ec))
        return ReadDeepZoomPlane(dzi, W, H);
    const std::vector<uint8_t> jpg = ReadFileBytes(flat.string(), 1ull << 32);
    return DecodeJpeg(jpg.data(), jpg.size(), W, H, 3, flat.string());
}

// What the folder says about its model, checked.
struct WebInfo {
    int W = 0, H = 0, nplanes = 0;
    std::string type, cs;
    std::array<int, 3> ycc{0, 0, 0};   // mycc: Y, Co, Cg planes
    std::vector<float> scale, bias, range;
};

// The light samples of an rbf or bilinear basis, and their tabulated functions (info.json's
// "basis" or, in older folders, materials.bin): values[(P·samples + s)·3 + k], mean (P = 0) in
// [0, 1] units, components as relight dequantises them, (byte − 127)/range[P − 1].
TabulatedLightBasis ReadTable(const JsonReader& J, const WebInfo& I, const fs::path& dir, const std::string& info) {
    TabulatedLightBasis t;
    t.planes = I.nplanes;
    if (I.type == "rbf") {
        t.sigma = J.At("sigma").Number(1e-4, 100.0);
        const JsonReader L = J.At("lights");
        if (L.Size() % 3 || L.Size() < 3 || L.Size() > 3 * 4096)
            L.Fail("expected 3 x (1..4096) numbers");
        for (size_t i = 0; i < L.Size(); i += 3)
            t.lights.push_back(Vec3(L.At(i).Number(-2, 2), L.At(i + 1).Number(-2, 2), L.At(i + 2).Number(-2, 2)));
        t.samples = int(t.lights.size());
    } else {
        t.resolution = J.At("resolution").Int(2, 256);
        t.samples = t.resolution * t.resolution;
    }
    const size_t n = size_t(I.nplanes + 1) * 3 * size_t(t.samples);
    if (n > (size_t(1) << 24))
        throw Error(info + ": a basis of " + std::to_string(n) + " values is larger than screenlit reads (16 M)");
    std::vector<double> raw(n);
    if (J.Has("basis")) {
        const JsonReader B = J.At("basis");
        if (B.Size() != n)
            B.Fail("expected (planes + 1) x 3 x " + std::to_string(t.samples) + " = " + std::to_string(n) +
                   " values, not " + std::to_string(B.Size()));
        for (size_t i = 0; i < n; ++i)
            raw[i] = B.At(i).Number(-1e6, 1e6);
    } else {
        const std::string bin = (dir / "materials.bin").string();
        const std::vector<uint8_t> b = ReadFileBytes(bin, uint64_t(n) + 1);
        if (b.size() != n)
            throw Error(bin + ": " + std::to_string(b.size()) + " bytes, not the basis's " + std::to_string(n) +
                        " (and info.json has no \"basis\")");
        std::copy(b.begin(), b.end(), raw.begin());
    }
    t.values.resize(n);
    const size_t per_plane = 3 * size_t(t.samples);
    for (size_t i = 0; i < n; ++i) {
        const size_t p = i / per_plane;
        t.values[i] = float(p == 0 ? raw[i] / 255.0 : (raw[i] - 127.0) / I.range[p - 1]);
    }
    return t;
}

WebInfo ReadWebInfo(const JsonReader& J) {
    WebInfo I;
    I.W = J.At("width").Int(1, kRtiMaxDimension);
    I.H = J.At("height").Int(1, kRtiMaxDimension);
    I.type = J.At("type").String();
    I.cs = J.String("colorspace", "rgb");
    const std::string fmt = J.String("format", "jpg");
    if (fmt != "jpg")
        J.At("format").Fail("'" + fmt + "' is not supported (jpg)");
    const bool pca = I.type == "rbf" || I.type == "bilinear";
    const bool ok = ((I.type == "hsh" || I.type == "ptm") && (I.cs == "rgb" || I.cs == "ycc")) ||
                    (I.type == "ptm" && I.cs == "lrgb") || (pca && (I.cs == "mrgb" || I.cs == "mycc"));
    if (!ok)
        J.At("type").Fail("type '" + I.type + "' with colorspace '" + I.cs +
                          "' is not supported (hsh or ptm with rgb or ycc, ptm/lrgb, rbf or bilinear with mrgb or mycc)");
    if (I.cs == "mycc") {
        const JsonReader Y = J.At("yccplanes");
        if (Y.Size() != 3)
            Y.Fail("expected 3 numbers (Y, Co and Cg planes)");
        for (int i = 0; i < 3; ++i)
            I.ycc[size_t(i)] = Y.At(size_t(i)).Int(0, 256);
        if (I.ycc[1] != I.ycc[2] || I.ycc[0] < I.ycc[1] || I.ycc[0] < 1)
            Y.Fail("expected Y >= Co = Cg planes, Y >= 1");
        I.nplanes = I.ycc[0] + I.ycc[1] + I.ycc[2];
    } else {
        I.nplanes = J.At("nplanes").Int(1, pca ? 256 : 1000);
    }
    const JsonReader mats = J.At("materials");
    if (mats.Size() != 1)
        mats.Fail(std::to_string(mats.Size()) + " materials: screenlit reads folders of one (relight writes one)");
    const JsonReader mat = mats.At(size_t(0));
    const size_t np = size_t(I.nplanes);
    if (mat.At("scale").Size() != np || mat.At("bias").Size() != np || (pca && mat.At("range").Size() != np))
        mat.Fail(std::string(pca ? "scale, bias and range" : "scale and bias") + " must have nplanes (" +
                 std::to_string(np) + ") values");
    for (size_t p = 0; p < np; ++p) {
        I.scale.push_back(float(mat.At("scale").At(p).Number(-1e6, 1e6)));
        I.bias.push_back(float(mat.At("bias").At(p).Number(-1e6, 1e6)));
        if (pca)
            I.range.push_back(float(mat.At("range").At(p).Number(1e-9, 1e9)));
    }
    return I;
}

// The model's coefficients as planes of the file: [term·3 + channel], and the terms added to
// them (YCC's chroma).
void MapCoefficients(const WebInfo& I, const JsonReader& J, RexrHeader& H, QuantizedReader& r,
                     const std::function<PlaneRef(int)>& ref) {
    const int np = I.nplanes;
    // relight's PTM order is 1, u, v, u², uv, v²; ours (the .ptm one) u², v², uv, u, v, 1.
    const int ours[6] = {5, 3, 4, 0, 2, 1};
    if (I.type == "hsh" || (I.type == "ptm" && I.cs != "lrgb")) {
        const bool ptm = I.type == "ptm";
        const int terms = np / 3;
        if (np % 3 || (ptm ? terms != 6 : (terms != 4 && terms != 9 && terms != 16)))
            J.At("nplanes").Fail(std::to_string(np) + " planes is not 3 x " + (ptm ? "6 PTM" : "(4, 9 or 16) HSH") + " terms");
        if (ptm)
            H.basis = "ptm";
        else
            H.order = terms == 4 ? 1 : terms == 9 ? 2 : 3;
        r.coeff.resize(size_t(terms) * 3);
        for (int j = 0; j < terms; ++j)
            for (int c = 0; c < 3; ++c)  // ycc: term j's luminance is plane 3j (its chroma planes unused)
                r.coeff[size_t(ptm ? ours[j] : j) * 3 + c] = ref(3 * j + (I.cs == "ycc" ? 0 : c));
        if (I.cs == "ycc") {
            // relight's YCbCrToRgb of (Y, Cb, Cr) with Cb, Cr = planes 1 and 2 (light-independent):
            // the chroma joins the constant term (weight 1/sqrt(2π) for HSH, 1 for PTM).
            const float w0 = ptm ? 1.0f : float(1.0 / std::sqrt(2.0 * kPi));
            const size_t t0 = size_t(ptm ? ours[0] : 0) * 3;
            const PlaneRef cb = ref(1), cr = ref(2);
            r.extra.push_back({t0 + 0, Scaled(cr, 1.402f / w0, -0.5f * 1.402f / w0)});
            r.extra.push_back({t0 + 1, Scaled(cb, -0.344136f / w0, 0.5f * 0.344136f / w0)});
            r.extra.push_back({t0 + 1, Scaled(cr, -0.714136f / w0, 0.5f * 0.714136f / w0)});
            r.extra.push_back({t0 + 2, Scaled(cb, 1.772f / w0, -0.5f * 1.772f / w0)});
        }
    } else if (I.type == "ptm") {
        // lrgb: plane_0 = chroma (0..255), plane_1 = L(1, u, v), plane_2 = L(u², uv, v²).
        if (np != 9)
            J.At("nplanes").Fail(std::to_string(np) + " planes is not what an lrgb PTM has (9)");
        H.basis = "ptm";
        r.lrgb = true;
        r.coeff.resize(6);
        for (int j = 0; j < 6; ++j)
            r.coeff[size_t(ours[j])] = ref(3 + j);
        for (int c = 0; c < 3; ++c)
            r.rgb.push_back(ref(c));  // chroma: (texel/255 − 0)·1, already ÷255
    } else {
        // rbf / bilinear: colour k of term P·3 + k is basis function (P, k); plane P − 1 (P ≥ 1)
        // weighs it, the mean (P = 0) has weight 1. mrgb: channel c = colour c. mycc: the colours
        // are Y, Co, Cg (relight's toRgb: R = Y + Co/2 − Cg/2, G = Y + Cg/2, B = Y − Co/2 − Cg/2);
        // the first 3·Co planes weigh the colours in turn, the rest Y only.
        H.basis = I.type;
        const float M[3][3] = {{1, 0.5f, -0.5f}, {1, 0, 0.5f}, {1, -0.5f, -0.5f}};
        const bool ycc = I.cs == "mycc";
        r.coeff.assign(size_t(np + 1) * 9, Constant(0.0f));
        for (int P = 0; P <= np; ++P)
            for (int k = 0; k < 3; ++k) {
                const int q = P - 1;
                const bool used = P == 0 || !ycc || (q < 3 * I.ycc[1] ? q % 3 == k : k == 0);
                if (!used)
                    continue;
                for (int c = 0; c < 3; ++c) {
                    const float m = ycc ? M[c][k] : float(c == k);
                    if (m != 0.0f)
                        r.coeff[(size_t(P) * 3 + k) * 3 + c] = P == 0 ? Constant(m) : Scaled(ref(q), m);
                }
            }
    }
}

}  // namespace

std::unique_ptr<RelightableReader> OpenRelightWeb(const std::string& path) {
    const fs::path dir = fs::is_directory(path) ? fs::path(path) : fs::path(path).parent_path();
    const std::string info = (dir / "info.json").string();
    if (!fs::exists(info))
        throw Error(path + ": not a relight web folder (no info.json)");
    const std::vector<uint8_t> text = ReadFileBytes(info, 1 << 26);
    const nlohmann::json j = JsonReader::ParseText(std::string(text.begin(), text.end()), info);
    const JsonReader J(j, info);
    const WebInfo I = ReadWebInfo(J);
    auto r = std::make_unique<QuantizedReader>();
    r->name = info;
    RexrHeader H = LegacyHeader("relight-web", I.W, I.H);
    H.color_space = ColourSpaceOf(J);
    if (I.type == "rbf" || I.type == "bilinear")
        H.table = ReadTable(J, I, dir, info);
    const int files = (I.nplanes + 2) / 3;
    r->decoded.resize(size_t(files));
    for (int f = 0; f < files; ++f)
        r->decoded[size_t(f)] = ReadPlaneImage(dir, f, I.W, I.H);
    // coefficient (0..1 units) = (texel/255 − bias)·scale; plane f channel c is quantity 3f+c.
    auto ref = [&](int q) {
        PlaneRef p;
        p.origin = r->decoded[size_t(q / 3)].data() + q % 3;
        p.px_stride = 3;
        p.row_stride = ptrdiff_t(I.W) * 3;
        p.mul = I.scale[size_t(q)] / 255.0f;
        p.add = -I.bias[size_t(q)] * I.scale[size_t(q)];
        return p;
    };
    MapCoefficients(I, J, H, *r, ref);
    if (auto it = j.find("lights"); it != j.end() && it->is_array() && it->size() % 3 == 0 && it->size() <= 3 * 100000)
        for (size_t i = 0; i + 2 < it->size(); i += 3)
            if ((*it)[i].is_number() && (*it)[i + 1].is_number() && (*it)[i + 2].is_number()) {
                const Vec3 l((*it)[i].get<double>(), (*it)[i + 1].get<double>(), (*it)[i + 2].get<double>());
                if (IsFinite(l) && Length(l) > 1e-6)
                    H.light_directions.push_back(Normalize(l));
            }
    r->header = H;
    return r;
}


}  // namespace legacy_io

namespace {

// One plane image's Deep Zoom pyramid into `dir`: levels ⌈log₂ max(W, H)⌉ (the image) down to
// 0 (1 × 1), each the 2 × 2 box mean of the one above (an odd edge kept whole); tiles of
// kTile pixels with kOverlap of their neighbours' on each side that has one.
void WriteDeepZoom(const fs::path& dir, const std::string& stem, std::vector<uint8_t> img, int W, int H, int quality) {
    constexpr int kTile = 254, kOverlap = 1;
    int level = 0;
    while ((int64_t(1) << level) < std::max(W, H))
        ++level;
    for (int L = level, w = W, h = H; L >= 0; --L) {
        const fs::path ld = dir / (stem + "_files") / std::to_string(L);
        fs::create_directories(ld);
        for (int ty = 0; ty * kTile < h; ++ty)
            for (int tx = 0; tx * kTile < w; ++tx) {
                const int x0 = tx * kTile - (tx ? kOverlap : 0), y0 = ty * kTile - (ty ? kOverlap : 0);
                const int x1 = std::min(w, (tx + 1) * kTile + kOverlap), y1 = std::min(h, (ty + 1) * kTile + kOverlap);
                std::vector<uint8_t> t(size_t(x1 - x0) * size_t(y1 - y0) * 3);
                for (int y = y0; y < y1; ++y)
                    std::memcpy(&t[size_t(y - y0) * size_t(x1 - x0) * 3], &img[(size_t(y) * w + x0) * 3], size_t(x1 - x0) * 3);
                const std::vector<uint8_t> jpg = EncodeJpeg(t.data(), x1 - x0, y1 - y0, 3, quality);
                const std::string path = (ld / (std::to_string(tx) + "_" + std::to_string(ty) + ".jpg")).string();
                std::ofstream out(path, std::ios::binary);
                out.write(reinterpret_cast<const char*>(jpg.data()), std::streamsize(jpg.size()));
                if (!out)
                    throw Error(path + ": cannot write (disk full?)");
            }
        const int nw = (w + 1) / 2, nh = (h + 1) / 2;
        std::vector<uint8_t> half(size_t(nw) * nh * 3);
        for (int y = 0; y < nh; ++y)
            for (int x = 0; x < nw; ++x)
                for (int c = 0; c < 3; ++c) {
                    int sum = 0, n = 0;
                    for (int dy = 0; dy < 2 && 2 * y + dy < h; ++dy)
                        for (int dx = 0; dx < 2 && 2 * x + dx < w; ++dx, ++n)
                            sum += img[(size_t(2 * y + dy) * w + 2 * x + dx) * 3 + c];
                    half[(size_t(y) * nw + x) * 3 + c] = uint8_t((sum + n / 2) / n);
                }
        img.swap(half);
        w = nw;
        h = nh;
    }
    std::ofstream xml(dir / (stem + ".dzi"));
    xml << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Image xmlns=\"http://schemas.microsoft.com/deepzoom/2008\" "
        << "Format=\"jpg\" Overlap=\"" << kOverlap << "\" TileSize=\"" << kTile << "\"><Size Height=\"" << H
        << "\" Width=\"" << W << "\"/></Image>\n";
    if (!xml)
        throw Error((dir / (stem + ".dzi")).string() + ": cannot write (disk full?)");
}

}  // namespace

QuantReport WriteRelightWeb(const std::string& dir, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force) {
    const int T = info.terms;
    if (T != 4 && T != 9)
        throw Error(dir + ": relight's web format holds 4 or 9 HSH terms, not " + std::to_string(T));
    const auto range = Ranges(info, band, true);  // [term·3 + c]
    // relight: coefficient = (texel/255 − bias)·scale  →  scale = max − min, bias = −min/scale.
    const int nplanes = 3 * T;
    std::vector<double> scale(static_cast<size_t>(nplanes)), bias(static_cast<size_t>(nplanes));
    QuantReport q;
    for (int p = 0; p < nplanes; ++p) {
        scale[size_t(p)] = std::max(double(range[size_t(p)].second) - range[size_t(p)].first, 1e-9);
        bias[size_t(p)] = -range[size_t(p)].first / scale[size_t(p)];
        q.max_step = std::max(q.max_step, scale[size_t(p)] / 255.0);
    }
    const size_t WH = size_t(info.width) * info.height;
    std::vector<std::vector<uint8_t>> planes(size_t(T), std::vector<uint8_t>(WH * 3));
    ForEachBand(info, band, [&](int y0, int, size_t px, const std::vector<float>& coeff) {
        for (int k = 0; k < T; ++k)
            for (int c = 0; c < 3; ++c) {
                const size_t p = size_t(k) * 3 + c;
                for (size_t i = 0; i < px; ++i)
                    planes[size_t(k)][(size_t(y0) * info.width + i) * 3 + c] =
                        Quantize((coeff[p * px + i] / scale[p] + bias[p]) * 255.0, q);
            }
    });
    StagedDir staged(dir, force);
    for (int k = 0; k < T; ++k) {
        const std::vector<uint8_t> jpg = EncodeJpeg(planes[size_t(k)].data(), info.width, info.height, 3, info.jpeg_quality);
        std::ofstream out(fs::path(staged.Path()) / ("plane_" + std::to_string(k) + ".jpg"), std::ios::binary);
        out.write(reinterpret_cast<const char*>(jpg.data()), std::streamsize(jpg.size()));
        if (!out)
            throw Error(dir + ": cannot write plane_" + std::to_string(k) + ".jpg (disk full?)");
        if (info.deepzoom)
            WriteDeepZoom(staged.Path(), "plane_" + std::to_string(k), std::move(planes[size_t(k)]), info.width,
                          info.height, info.jpeg_quality);
    }
    nlohmann::json j;
    j["width"] = info.width;
    j["height"] = info.height;
    j["format"] = "jpg";
    j["type"] = "hsh";
    j["colorspace"] = "rgb";
    j["nplanes"] = nplanes;
    j["quality"] = info.jpeg_quality;
    if (info.color_space != "sRGB")
        j["colorprofile"] = "RGB";  // linear values, as relight marks its linear fits (readers without it see sRGB)
    std::vector<double> lights;
    for (const Vec3& l : info.lights)
        for (double v : {l.x, l.y, l.z})
            lights.push_back(std::round(v * 1000) / 1000);
    j["lights"] = lights;
    nlohmann::json material;
    material["scale"] = scale;
    material["bias"] = bias;
    j["materials"] = nlohmann::json::array({material});
    std::ofstream out(fs::path(staged.Path()) / "info.json");
    out << j.dump(1) << "\n";
    out.close();
    if (!out)
        throw Error(dir + ": cannot write info.json (disk full?)");
    staged.Commit();
    return q;
}


}  // namespace screenlit
