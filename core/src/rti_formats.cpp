// SPDX-License-Identifier: MIT
// Readers and writers of .rti, .ptm and relight's web format. Every count and size in a
// header is checked against the file's real length before anything is allocated.
#include "screenlit/rti_formats.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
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

namespace {


// One quantised coefficient plane in the file's bytes, addressed top row first:
// value(x, y) = byte(origin + y·row_stride + x·px_stride) · mul + add.
struct PlaneRef {
    const uint8_t* origin = nullptr;
    ptrdiff_t px_stride = 1, row_stride = 0;
    float mul = 1.0f, add = 0.0f;
    float At(int x, int y) const { return float(origin[ptrdiff_t(y) * row_stride + ptrdiff_t(x) * px_stride]) * mul + add; }
};

// A reader over quantised planes: the .rti, .ptm and web readers only fill these.
class QuantizedReader final : public RelightableReader {
public:
    RexrHeader header;
    std::string name;
    std::vector<uint8_t> file;                    // the raw file (raw bodies point into it)
    std::vector<std::vector<uint8_t>> decoded;    // decoded JPEG planes
    bool lrgb = false;
    std::vector<PlaneRef> coeff;  // [term·3 + channel]; for LRGB: [term] luminance (÷255)
    std::vector<PlaneRef> rgb;    // LRGB chroma, ÷255

    const RexrHeader& Header() const override { return header; }
    void ReadBand(int y0, int rows, RexrBand& b, unsigned /*parts: every part is derived*/) override {
        const RexrHeader& H = header;
        if (y0 < 0 || rows < 1 || int64_t(y0) + rows > H.height)
            throw Error(name + ": rows out of range");
        const int T = H.Terms();
        b.Resize(y0, rows, H.width, T);
        const size_t px = b.Pixels();
        ParallelFor(0, rows, [&](int64_t r) {
            const int y = y0 + int(r);
            for (int x = 0; x < H.width; ++x) {
                const size_t p = size_t(r) * H.width + x;
                for (int k = 0; k < T; ++k)
                    for (int c = 0; c < 3; ++c)
                        b.coeff[(size_t(k) * 3 + c) * px + p] =
                            lrgb ? coeff[size_t(k)].At(x, y) * rgb[size_t(c)].At(x, y) : coeff[size_t(k) * 3 + c].At(x, y);
            }
        });
        DeriveLambertian(H, b);
    }
};

RexrHeader LegacyHeader(const char* format, int w, int h) {
    RexrHeader H;
    H.format = format;
    H.width = w;
    H.height = h;
    H.color_space = "sRGB";
    H.sampled_cone_deg = 90.0;  // no record of the lights: the whole hemisphere is "sampled"
    H.blend_width_deg = 15.0;
    return H;
}

// ---- text cursor over a header --------------------------------------------------------

struct Cursor {
    const std::vector<uint8_t>& b;
    size_t pos = 0;
    const std::string& name;

    bool AtEnd() const { return pos >= b.size(); }
    // One line without its "\n" / "\r\n" and trailing blanks; at most 4096 bytes.
    std::string Line() {
        std::string s;
        while (pos < b.size() && b[pos] != '\n') {
            if (s.size() >= 4096)
                throw Error(name + ": header line longer than 4096 bytes (not a text header)");
            s.push_back(char(b[pos++]));
        }
        if (pos >= b.size())
            throw Error(name + ": truncated header");
        ++pos;
        while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t'))
            s.pop_back();
        return s;
    }
    // One whitespace-separated token (at most 64 bytes).
    std::string Token() {
        while (pos < b.size() && std::isspace(b[pos]))
            ++pos;
        std::string s;
        while (pos < b.size() && !std::isspace(b[pos])) {
            if (s.size() >= 64)
                throw Error(name + ": malformed header (a token longer than 64 bytes)");
            s.push_back(char(b[pos++]));
        }
        if (s.empty())
            throw Error(name + ": truncated header");
        return s;
    }
    // Skips blanks to the end of the current line (the binary body starts after it).
    void EndLine() {
        while (pos < b.size() && (b[pos] == ' ' || b[pos] == '\t' || b[pos] == '\r'))
            ++pos;
        if (pos >= b.size() || b[pos] != '\n')
            throw Error(name + ": malformed header (expected the end of a line)");
        ++pos;
    }
};

long ParseInt(const std::string& s, long lo, long hi, const std::string& name, const char* what) {
    char* end = nullptr;
    errno = 0;
    const long v = std::strtol(s.c_str(), &end, 10);
    if (s.empty() || *end || errno || v < lo || v > hi)
        throw Error(name + ": " + what + " '" + s + "' is not an integer in " + std::to_string(lo) + ".." +
                    std::to_string(hi));
    return v;
}

double ParseFloat(const std::string& s, const std::string& name, const char* what) {
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end || !std::isfinite(v) || std::fabs(v) > 1e30)
        throw Error(name + ": " + what + " '" + s + "' is not a finite number");
    return v;
}

std::vector<std::string> SplitWords(const std::string& s) {
    std::istringstream in(s);
    std::vector<std::string> w;
    for (std::string t; in >> t;)
        w.push_back(t);
    return w;
}

float LittleFloat(const uint8_t* p) {
    uint32_t u = uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
    float f;
    std::memcpy(&f, &u, 4);
    return f;
}

// "#screenlit colorSpace=… defaultLight=x,y,z sampledConeDeg=… blendWidthDeg=… sampledHull=x,y,z;…"
// A comment: anything it does not understand is ignored (the file stays readable).
void ParseScreenlitComment(const std::string& line, RexrHeader& H) {
    for (const std::string& kv : SplitWords(line.substr(10))) {
        const size_t eq = kv.find('=');
        if (eq == std::string::npos)
            continue;
        const std::string k = kv.substr(0, eq), v = kv.substr(eq + 1);
        auto vec = [](const std::string& s, Vec3& out) {
            double a, b, c;
            char tail;
            if (std::sscanf(s.c_str(), "%lf,%lf,%lf%c", &a, &b, &c, &tail) != 3)
                return false;
            out = Vec3(a, b, c);
            return IsFinite(out) && std::fabs(Length(out) - 1.0) < 1e-3;
        };
        auto num = [](const std::string& s, double lo, double hi, double& out) {
            char* end = nullptr;
            const double d = std::strtod(s.c_str(), &end);
            if (s.empty() || *end || !(d >= lo && d <= hi))
                return false;
            out = d;
            return true;
        };
        Vec3 l;
        if (k == "colorSpace" && (v == "sRGB" || v == "lin_rec709"))
            H.color_space = v;
        else if (k == "defaultLight" && vec(v, l))
            H.default_light = Normalize(l);
        else if (k == "sampledConeDeg")
            num(v, 0, 90, H.sampled_cone_deg);
        else if (k == "blendWidthDeg")
            num(v, 0, 90, H.blend_width_deg);
        else if (k == "sampledHull") {
            std::vector<Vec3> hull;
            std::istringstream in(v);
            for (std::string s; std::getline(in, s, ';') && hull.size() < 4096;)
                if (vec(s, l))
                    hull.push_back(Normalize(l));
                else
                    return;  // malformed: keep the cone
            H.sampled_hull = hull;
        }
    }
}

}  // namespace

// ---- .rti ------------------------------------------------------------------------------

std::unique_ptr<RelightableReader> ParseRtiBytes(std::vector<uint8_t> bytes, const std::string& name) {
    auto r = std::make_unique<QuantizedReader>();
    r->name = name;
    r->file = std::move(bytes);
    const std::vector<uint8_t>& b = r->file;
    Cursor cur{b, 0, name};
    if (b.size() < 7 || std::memcmp(b.data(), "#HSH1.2", 7) != 0)
        throw Error(name + ": not an HSH .rti file (it must start with #HSH1.2)");
    cur.Line();
    RexrHeader H = LegacyHeader("rti", 0, 0);
    std::string line;
    for (int n = 0;; ++n) {
        if (n > 100000)
            throw Error(name + ": more than 100000 comment lines");
        line = cur.Line();
        if (line.empty() || line[0] != '#')
            break;
        if (line.rfind("#screenlit ", 0) == 0)
            ParseScreenlitComment(line, H);
    }
    const long type = ParseInt(line, 0, 1000, name, "RTI type");
    if (type != 3)
        throw Error(name + ": RTI type " + std::to_string(type) + " is not supported (only 3 = HSH)");
    std::vector<std::string> w = SplitWords(cur.Line());
    if (w.size() != 3)
        throw Error(name + ": expected 'width height channels' on the third header line");
    const long W = ParseInt(w[0], 1, kRtiMaxDimension, name, "width");
    const long Hh = ParseInt(w[1], 1, kRtiMaxDimension, name, "height");
    if (ParseInt(w[2], 1, 1000, name, "channels") != 3)
        throw Error(name + ": channels " + w[2] + " is not supported (3)");
    w = SplitWords(cur.Line());
    if (w.size() < 1)
        throw Error(name + ": expected 'terms basis_type element_size'");
    long T = ParseInt(w[0], 1, 1000, name, "terms");
    if (T == 1) T = 4;  // legacy headers (RTIViewer)
    if (T == 2) T = 9;
    if (T != 4 && T != 9 && T != 16)
        throw Error(name + ": " + std::to_string(T) + " terms is not supported (4, 9 or 16)");
    if (w.size() >= 3 && w[2] != "1")
        throw Error(name + ": element size " + w[2] + " is not supported (1 byte per coefficient)");
    const uint64_t body = 8 * uint64_t(T) + uint64_t(W) * uint64_t(Hh) * 3 * uint64_t(T);
    if (b.size() - cur.pos < body)
        throw Error(name + ": truncated: " + std::to_string(W) + "x" + std::to_string(Hh) + " x " + std::to_string(T) +
                    " terms needs " + std::to_string(body) + " bytes after the header, the file has " +
                    std::to_string(b.size() - cur.pos));
    H.width = int(W);
    H.height = int(Hh);
    H.order = T == 4 ? 1 : T == 9 ? 2 : 3;
    const uint8_t* base = b.data() + cur.pos;
    const uint8_t* data = base + 8 * T;
    for (long t = 0; t < T; ++t) {
        const float scale = LittleFloat(base + 4 * t), bias = LittleFloat(base + 4 * (T + t));
        if (!std::isfinite(scale) || !std::isfinite(bias) || std::fabs(scale) > 1e6f || std::fabs(bias) > 1e6f)
            throw Error(name + ": scale/bias of term " + std::to_string(t) + " is not a finite number within 1e6");
    }
    r->coeff.resize(size_t(T) * 3);
    for (long t = 0; t < T; ++t)
        for (int c = 0; c < 3; ++c) {
            PlaneRef& p = r->coeff[size_t(t) * 3 + c];
            p.origin = data + size_t(c) * T + t;
            p.px_stride = 3 * T;
            p.row_stride = ptrdiff_t(W) * 3 * T;
            p.mul = LittleFloat(base + 4 * t) / 255.0f;
            p.add = LittleFloat(base + 4 * (T + t));
        }
    r->header = H;
    return r;
}

// ---- .ptm ------------------------------------------------------------------------------

std::unique_ptr<RelightableReader> ParsePtmBytes(std::vector<uint8_t> bytes, const std::string& name) {
    auto r = std::make_unique<QuantizedReader>();
    r->name = name;
    r->file = std::move(bytes);
    const std::vector<uint8_t>& b = r->file;
    Cursor cur{b, 0, name};
    if (b.size() < 7 || std::memcmp(b.data(), "PTM_1.", 6) != 0)
        throw Error(name + ": not a .ptm file (it must start with PTM_1.1 or PTM_1.2)");
    const std::string version = cur.Line();
    if (version != "PTM_1.1" && version != "PTM_1.2")
        throw Error(name + ": PTM version '" + version.substr(0, 16) + "' is not supported (PTM_1.1, PTM_1.2)");
    const std::string format = cur.Token();
    const bool jpeg = format == "PTM_FORMAT_JPEG_RGB" || format == "PTM_FORMAT_JPEG_LRGB";
    const bool lrgb = format == "PTM_FORMAT_LRGB" || format == "PTM_FORMAT_JPEG_LRGB";
    if (!jpeg && format != "PTM_FORMAT_RGB" && format != "PTM_FORMAT_LRGB")
        throw Error(name + ": " + format + " is not supported (PTM_FORMAT_RGB, _LRGB, _JPEG_RGB, _JPEG_LRGB)");
    const long W = ParseInt(cur.Token(), 1, kRtiMaxDimension, name, "width");
    const long Hh = ParseInt(cur.Token(), 1, kRtiMaxDimension, name, "height");
    float scale[6];
    int bias[6];
    for (float& s : scale)
        s = float(ParseFloat(cur.Token(), name, "scale"));
    for (int& v : bias)
        v = int(ParseInt(cur.Token(), -1000000, 1000000, name, "bias"));
    const uint64_t WH = uint64_t(W) * uint64_t(Hh);
    RexrHeader H = LegacyHeader("ptm", int(W), int(Hh));
    H.basis = "ptm";
    H.order = 2;  // the biquadratic
    r->header = H;
    r->lrgb = lrgb;
    auto lum_ref = [&](int i, const uint8_t* origin, ptrdiff_t px, ptrdiff_t row) {
        PlaneRef p;
        p.origin = origin;
        p.px_stride = px;
        p.row_stride = row;
        p.mul = scale[i] / 255.0f;  // a_i = (byte − bias_i)·scale_i, 0..255 units → ÷255
        p.add = -float(bias[i]) * scale[i] / 255.0f;
        return p;
    };
    auto rgb_ref = [&](const uint8_t* origin, ptrdiff_t px, ptrdiff_t row) {
        PlaneRef p;
        p.origin = origin;
        p.px_stride = px;
        p.row_stride = row;
        p.mul = 1.0f / 255.0f;
        p.add = 0.0f;
        return p;
    };
    // Rows are stored bottom row first: top row y is stored row H−1−y.
    const ptrdiff_t last = ptrdiff_t(Hh) - 1;
    if (!jpeg) {
        cur.EndLine();
        const uint64_t body = lrgb ? WH * 9 : WH * 18;
        if (b.size() - cur.pos < body)
            throw Error(name + ": truncated: " + std::to_string(W) + "x" + std::to_string(Hh) + " " + format + " needs " +
                        std::to_string(body) + " bytes of coefficients, the file has " +
                        std::to_string(b.size() - cur.pos));
        const uint8_t* d = b.data() + cur.pos;
        if (lrgb && version == "PTM_1.1") {  // 9 bytes per pixel, interleaved
            for (int i = 0; i < 6; ++i)
                r->coeff.push_back(lum_ref(i, d + last * W * 9 + i, 9, -ptrdiff_t(W) * 9));
            for (int c = 0; c < 3; ++c)
                r->rgb.push_back(rgb_ref(d + last * W * 9 + 6 + c, 9, -ptrdiff_t(W) * 9));
        } else if (lrgb) {  // all a0..a5, then all R,G,B
            for (int i = 0; i < 6; ++i)
                r->coeff.push_back(lum_ref(i, d + last * W * 6 + i, 6, -ptrdiff_t(W) * 6));
            const uint8_t* rgb = d + WH * 6;
            for (int c = 0; c < 3; ++c)
                r->rgb.push_back(rgb_ref(rgb + last * W * 3 + c, 3, -ptrdiff_t(W) * 3));
        } else {  // three blocks R, G, B of a0..a5 per pixel
            r->coeff.resize(18);
            for (int c = 0; c < 3; ++c)
                for (int i = 0; i < 6; ++i)
                    r->coeff[size_t(i) * 3 + c] = lum_ref(i, d + c * WH * 6 + last * W * 6 + i, 6, -ptrdiff_t(W) * 6);
        }
        return r;
    }
    // JPEG bodies: quality, then 7 arrays of n ints, then the n grayscale streams.
    const int n = lrgb ? 9 : 18;
    ParseInt(cur.Token(), 0, 100, name, "JPEG quality");
    std::array<std::array<long, 18>, 7> arr{};
    const char* what[7] = {"transform", "motion_x", "motion_y", "order", "reference", "size", "overflow"};
    for (int a = 0; a < 7; ++a)
        for (int i = 0; i < n; ++i)
            arr[size_t(a)][size_t(i)] = ParseInt(cur.Token(), a == 4 ? -1 : a < 3 ? -1000000 : 0,
                                                 a < 3 ? 1000000 : a == 3 ? n - 1 : a == 4 ? n - 1 : 2000000000L, name,
                                                 what[a]);
    cur.EndLine();
    const auto &transform = arr[0], &mx = arr[1], &my = arr[2], &order = arr[3], &ref = arr[4], &size = arr[5],
               &overflow = arr[6];
    // docs/format.md and ../shared/reference/ptm-jpeg.md: planes are stored in index order;
    // order[p] is the step at which plane p is reconstructed, from its reference (decoded at
    // an earlier step) when it has one.
    std::array<int, 18> step_plane{};  // step_plane[s] = the plane decoded at step s
    for (int i = 0; i < n; ++i) {
        const size_t u = size_t(i);
        if (mx[u] != 0 || my[u] != 0 || (transform[u] != 0 && transform[u] != 1))
            throw Error(name + ": JPEG plane " + std::to_string(i) + " uses motion compensation (transform " +
                        std::to_string(transform[u]) + ", motion " + std::to_string(mx[u]) + "," +
                        std::to_string(my[u]) + "): not supported");
    }
    PtmJpegPlan plan;
    for (int i = 0; i < n; ++i) {
        plan.order.push_back(int(order[size_t(i)]));
        plan.reference.push_back(int(ref[size_t(i)]));
        plan.transform.push_back(int(transform[size_t(i)]));
    }
    CheckPtmJpegPlan(plan, n, name);
    for (int i = 0; i < n; ++i)
        step_plane[size_t(order[size_t(i)])] = i;
    // Plane p's stream starts after every lower-index plane's stream and overflow records.
    std::array<uint64_t, 18> offset{};
    uint64_t need = 0;
    for (int i = 0; i < n; ++i) {
        offset[size_t(i)] = need;
        need += uint64_t(size[size_t(i)]) + 5 * uint64_t(overflow[size_t(i)]);
    }
    if (b.size() - cur.pos < need)
        throw Error(name + ": truncated: the JPEG planes need " + std::to_string(need) + " bytes, the file has " +
                    std::to_string(b.size() - cur.pos));
    r->decoded.resize(size_t(n));
    for (int k = 0; k < n; ++k) {
        const int p = step_plane[size_t(k)];
        const std::string plane = name + ": JPEG plane " + std::to_string(p);
        const size_t at = cur.pos + size_t(offset[size_t(p)]);
        std::vector<uint8_t> pix = DecodeJpeg(b.data() + at, size_t(size[size_t(p)]), int(W), int(Hh), 1, plane);
        if (ref[size_t(p)] >= 0)
            PredictPtmPlane(pix, r->decoded[size_t(ref[size_t(p)])], int(transform[size_t(p)]));
        const uint8_t* e = b.data() + at + size_t(size[size_t(p)]);
        for (long o = 0; o < overflow[size_t(p)]; ++o, e += 5) {  // 4-byte big-endian index + value
            const uint64_t idx = uint64_t(e[0]) << 24 | uint64_t(e[1]) << 16 | uint64_t(e[2]) << 8 | e[3];
            if (idx >= WH)
                throw Error(plane + ": overflow record for pixel " + std::to_string(idx) + " outside the image");
            pix[size_t(idx)] = e[4];
        }
        r->decoded[size_t(p)] = std::move(pix);
    }
    auto plane_origin = [&](int p) { return r->decoded[size_t(p)].data() + last * W; };
    if (lrgb) {
        for (int i = 0; i < 6; ++i)
            r->coeff.push_back(lum_ref(i, plane_origin(i), 1, -ptrdiff_t(W)));
        for (int c = 0; c < 3; ++c)
            r->rgb.push_back(rgb_ref(plane_origin(6 + c), 1, -ptrdiff_t(W)));
    } else {
        r->coeff.resize(18);
        for (int c = 0; c < 3; ++c)
            for (int i = 0; i < 6; ++i)
                r->coeff[size_t(i) * 3 + c] = lum_ref(i, plane_origin(c * 6 + i), 1, -ptrdiff_t(W));
    }
    return r;
}

// ---- relight web format ------------------------------------------------------------------

namespace {

std::unique_ptr<RelightableReader> OpenRelightWeb(const std::string& path) {
    const fs::path dir = fs::is_directory(path) ? fs::path(path) : fs::path(path).parent_path();
    const std::string info = (dir / "info.json").string();
    if (!fs::exists(info))
        throw Error(path + ": not a relight web folder (no info.json)");
    const std::vector<uint8_t> text = ReadFileBytes(info, 1 << 24);
    const nlohmann::json j = JsonReader::ParseText(std::string(text.begin(), text.end()), info);
    const JsonReader J(j, info);
    const int W = J.At("width").Int(1, kRtiMaxDimension), Hh = J.At("height").Int(1, kRtiMaxDimension);
    const std::string type = J.At("type").String(), cs = J.String("colorspace", "rgb");
    const std::string fmt = J.String("format", "jpg");
    if (fmt != "jpg")
        J.At("format").Fail("'" + fmt + "' is not supported (jpg)");
    const int nplanes = J.At("nplanes").Int(1, 1000);
    auto r = std::make_unique<QuantizedReader>();
    r->name = info;
    RexrHeader H = LegacyHeader("relight-web", W, Hh);
    int terms = 0;
    if (type == "hsh" && cs == "rgb") {
        terms = nplanes / 3;
        if (nplanes % 3 || (terms != 4 && terms != 9 && terms != 16))
            J.At("nplanes").Fail(std::to_string(nplanes) + " planes is not 3 x (4, 9 or 16) HSH terms");
        H.order = terms == 4 ? 1 : terms == 9 ? 2 : 3;
    } else if (type == "ptm" && (cs == "rgb" || cs == "lrgb")) {
        if (nplanes != (cs == "rgb" ? 18 : 9))
            J.At("nplanes").Fail(std::to_string(nplanes) + " planes is not what a " + cs + " PTM has (" +
                                 (cs == "rgb" ? "18" : "9") + ")");
        H.basis = "ptm";
        terms = 6;
    } else {
        J.At("type").Fail("type '" + type + "' with colorspace '" + cs +
                          "' is not supported (hsh/rgb, ptm/rgb, ptm/lrgb)");
    }
    const JsonReader mat = J.At("materials").At(size_t(0));
    if (mat.At("scale").Size() != size_t(nplanes) || mat.At("bias").Size() != size_t(nplanes))
        mat.Fail("scale and bias must have nplanes (" + std::to_string(nplanes) + ") values");
    std::vector<float> scale(static_cast<size_t>(nplanes)), bias(static_cast<size_t>(nplanes));
    for (int p = 0; p < nplanes; ++p) {
        scale[size_t(p)] = float(mat.At("scale").At(size_t(p)).Number(-1e6, 1e6));
        bias[size_t(p)] = float(mat.At("bias").At(size_t(p)).Number(-1e6, 1e6));
    }
    const int files = (nplanes + 2) / 3;
    r->decoded.resize(size_t(files));
    for (int f = 0; f < files; ++f) {
        const std::string plane = (dir / ("plane_" + std::to_string(f) + ".jpg")).string();
        const std::vector<uint8_t> jpg = ReadFileBytes(plane, 1ull << 32);
        r->decoded[size_t(f)] = DecodeJpeg(jpg.data(), jpg.size(), W, Hh, 3, plane);
    }
    // coefficient (0..1 units) = (texel/255 − bias)·scale; plane f channel c is quantity 3f+c.
    auto ref = [&](int q) {
        PlaneRef p;
        p.origin = r->decoded[size_t(q / 3)].data() + q % 3;
        p.px_stride = 3;
        p.row_stride = ptrdiff_t(W) * 3;
        p.mul = scale[size_t(q)] / 255.0f;
        p.add = -bias[size_t(q)] * scale[size_t(q)];
        return p;
    };
    if (H.basis != "ptm") {
        for (int k = 0; k < terms; ++k)
            for (int c = 0; c < 3; ++c)
                r->coeff.push_back(ref(3 * k + c));
    } else if (cs == "rgb") {
        // relight's PTM order is 1, u, v, u², uv, v²; ours (the .ptm one) u², v², uv, u, v, 1.
        const int ours[6] = {5, 3, 4, 0, 2, 1};
        r->coeff.resize(18);
        for (int j = 0; j < 6; ++j)
            for (int c = 0; c < 3; ++c)
                r->coeff[size_t(ours[j]) * 3 + c] = ref(3 * j + c);
    } else {
        // lrgb: plane_0 = chroma (0..255), plane_1 = L(1, u, v), plane_2 = L(u², uv, v²).
        r->lrgb = true;
        const int ours[6] = {5, 3, 4, 0, 2, 1};
        r->coeff.resize(6);
        for (int j = 0; j < 6; ++j)
            r->coeff[size_t(ours[j])] = ref(3 + j);
        for (int c = 0; c < 3; ++c)
            r->rgb.push_back(ref(c));  // chroma: (texel/255 − 0)·1, already ÷255
    }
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

}  // namespace

// ---- detection and opening ----------------------------------------------------------------

RelightableFormat DetectRelightableFormat(const std::string& path) {
    std::error_code ec;
    if (fs::is_directory(path, ec))
        return fs::exists(fs::path(path) / "info.json", ec) ? RelightableFormat::RelightWeb : RelightableFormat::Unknown;
    if (fs::path(path).filename() == "info.json")
        return RelightableFormat::RelightWeb;
    char head[8] = {};
    std::ifstream in(path, std::ios::binary);
    in.read(head, 8);
    const auto got = in.gcount();
    if (got >= 4 && (unsigned char)head[0] == 0x76 && (unsigned char)head[1] == 0x2f && (unsigned char)head[2] == 0x31 &&
        (unsigned char)head[3] == 0x01)
        return RelightableFormat::Rexr;
    if (got >= 7 && std::memcmp(head, "#HSH1.2", 7) == 0)
        return RelightableFormat::Rti;
    if (got >= 6 && std::memcmp(head, "PTM_1.", 6) == 0)
        return RelightableFormat::Ptm;
    return RelightableFormat::Unknown;
}

const char* RelightableFormatName(RelightableFormat f) {
    switch (f) {
    case RelightableFormat::Rexr: return "rexr";
    case RelightableFormat::Rti: return "rti";
    case RelightableFormat::Ptm: return "ptm";
    case RelightableFormat::RelightWeb: return "relight-web";
    case RelightableFormat::Unknown: break;
    }
    return "unknown";
}

std::unique_ptr<RelightableReader> OpenRelightable(const std::string& path) {
    switch (DetectRelightableFormat(path)) {
    case RelightableFormat::Rexr: return std::make_unique<RexrReader>(path);
    case RelightableFormat::Rti: return ParseRtiBytes(ReadFileBytes(path, kRtiMaxFileBytes), path);
    case RelightableFormat::Ptm: return ParsePtmBytes(ReadFileBytes(path, kRtiMaxFileBytes), path);
    case RelightableFormat::RelightWeb: return OpenRelightWeb(path);
    case RelightableFormat::Unknown: break;
    }
    std::error_code ec;
    if (!fs::exists(path, ec))
        throw Error(path + ": cannot open file");
    // Named for one of them: say what that one needs.
    const std::string ext = LowercaseExtension(path);
    if (ext == ".rexr" || ext == ".exr")
        throw Error(path + ": not an OpenEXR file (no EXR magic number)");
    if (ext == ".rti")
        throw Error(path + ": not an HSH .rti file (it must start with #HSH1.2)");
    if (ext == ".ptm")
        throw Error(path + ": not a .ptm file (it must start with PTM_1.1 or PTM_1.2)");
    throw Error(path + ": not a relightable image (.rexr, .rti HSH, .ptm, or a relight web folder)");
}

// ---- the model's Lambertian part ------------------------------------------------------------

void DeriveLambertian(const RexrHeader& h, RexrBand& b) {
    // M = (LᵀL)⁻¹Lᵀ·B maps coefficients to ρ·n: a least-squares Lambertian fit of the
    // model over the zenith, 12 azimuths at 20° and 24 at 40° and 60°... (37 directions).
    const int T = b.terms;
    std::vector<Vec3> dirs{Vec3(0, 0, 1)};
    const int counts[3] = {6, 12, 18};
    const double zen[3] = {20, 40, 60};
    for (int ring = 0; ring < 3; ++ring)
        for (int a = 0; a < counts[ring]; ++a) {
            const double t = zen[ring] * kPi / 180, p = 2 * kPi * (a + 0.5 * ring) / counts[ring];
            dirs.push_back(Vec3(std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)));
        }
    Eigen::MatrixXd L(dirs.size(), 3), B(dirs.size(), T);
    std::vector<double> w(static_cast<size_t>(T));
    for (size_t i = 0; i < dirs.size(); ++i) {
        L.row(Eigen::Index(i)) << dirs[i].x, dirs[i].y, dirs[i].z;
        ModelBasis(h, dirs[i], w.data());
        for (int k = 0; k < T; ++k)
            B(Eigen::Index(i), k) = w[size_t(k)];
    }
    const Eigen::MatrixXd M = (L.transpose() * L).ldlt().solve(L.transpose() * B);  // 3 × T
    const size_t px = b.Pixels();
    ParallelFor(0, b.rows, [&](int64_t r) {
        for (int x = 0; x < b.width; ++x) {
            const size_t p = size_t(r) * b.width + x;
            Vec3 g[3], sum;
            for (int c = 0; c < 3; ++c) {
                double v[3] = {0, 0, 0};
                for (int k = 0; k < T; ++k) {
                    const double ck = b.coeff[(size_t(k) * 3 + c) * px + p];
                    v[0] += M(0, k) * ck;
                    v[1] += M(1, k) * ck;
                    v[2] += M(2, k) * ck;
                }
                g[c] = Vec3(v[0], v[1], v[2]);
                sum += g[c];
            }
            const Vec3 n = Length(sum) > 1e-12 && sum.z > 0 ? Normalize(sum) : Vec3(0, 0, 1);
            b.normal[p] = float(n.x);
            b.normal[px + p] = float(n.y);
            b.normal[2 * px + p] = float(n.z);
            for (int c = 0; c < 3; ++c)
                b.albedo[size_t(c) * px + p] = float(std::max(0.0, Dot(n, g[c])));
        }
    });
    FillPreview(h, b);
}

void FillPreview(const RexrHeader& h, RexrBand& b) {
    std::vector<double> w(static_cast<size_t>(b.terms));
    ModelBasis(h, h.default_light, w.data());
    const size_t px = b.Pixels();
    for (int c = 0; c < 3; ++c)
        for (size_t p = 0; p < px; ++p) {
            double v = 0;
            for (int k = 0; k < b.terms; ++k)
                v += w[size_t(k)] * b.coeff[(size_t(k) * 3 + c) * px + p];
            b.preview[size_t(c) * px + p] = float(v);
        }
}

// ---- writers ----------------------------------------------------------------------------

namespace {

constexpr int kWriteBand = 64;

// The writers' one walk over the coefficient bands: f(y0, rows, pixels, coeff).
template <class F>
void ForEachBand(const LegacyWriteInfo& info, const CoeffBandFn& band, F&& f) {
    std::vector<float> coeff;
    for (int y0 = 0; y0 < info.height; y0 += kWriteBand) {
        const int rows = std::min(kWriteBand, info.height - y0);
        band(y0, rows, coeff);
        f(y0, rows, size_t(rows) * info.width, coeff);
    }
}

// Per-term [min, max] over all pixels and channels (.rti, .ptm), or per term and channel (web).
std::vector<std::pair<float, float>> Ranges(const LegacyWriteInfo& info, const CoeffBandFn& band, bool per_channel) {
    const int T = info.terms, C = per_channel ? 3 : 1;
    std::vector<std::pair<float, float>> r(size_t(T) * C, {INFINITY, -INFINITY});
    ForEachBand(info, band, [&](int, int, size_t px, const std::vector<float>& coeff) {
        for (int k = 0; k < T; ++k)
            for (int c = 0; c < 3; ++c) {
                auto& mm = r[size_t(k) * C + (per_channel ? c : 0)];
                const float* v = &coeff[(size_t(k) * 3 + c) * px];
                for (size_t p = 0; p < px; ++p) {
                    if (!std::isfinite(v[p]))
                        throw Error("a coefficient is not finite (term " + std::to_string(k) + ")");
                    mm.first = std::min(mm.first, v[p]);
                    mm.second = std::max(mm.second, v[p]);
                }
            }
    });
    return r;
}

uint8_t Quantize(double v, QuantReport& q) {
    const double r = std::round(v);
    ++q.values;
    if (r < 0 || r > 255) {
        ++q.clipped;
        return r < 0 ? 0 : 255;
    }
    return uint8_t(r);
}

std::string ScreenlitComment(const LegacyWriteInfo& info) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "#screenlit colorSpace=%s defaultLight=%.6f,%.6f,%.6f sampledConeDeg=%.4f blendWidthDeg=%.4f",
                  info.color_space.c_str(), info.default_light.x, info.default_light.y, info.default_light.z,
                  info.sampled_cone_deg, info.blend_width_deg);
    std::string s = buf;
    if (!info.sampled_hull.empty()) {
        s += " sampledHull=";
        for (size_t i = 0; i < info.sampled_hull.size(); ++i) {
            std::snprintf(buf, sizeof buf, "%s%.6f,%.6f,%.6f", i ? ";" : "", info.sampled_hull[i].x,
                          info.sampled_hull[i].y, info.sampled_hull[i].z);
            s += buf;
        }
    }
    return s + "\n";
}

void PutFloat(std::ostream& out, float f) {
    uint32_t u;
    std::memcpy(&u, &f, 4);
    const char b[4] = {char(u & 0xff), char(u >> 8 & 0xff), char(u >> 16 & 0xff), char(u >> 24 & 0xff)};
    out.write(b, 4);
}

// A file written through a staged (temporary) name: `body` streams into it; renamed at the end.
void WriteStagedFile(const std::string& path, bool force, const std::function<void(std::ostream&)>& body) {
    StagedFile staged(path, force);
    {
        errno = 0;
        std::ofstream out(staged.Path(), std::ios::binary);
        body(out);
        out.close();
        if (!out)
            throw Error(path + ": cannot write" + WriteFailureReason(staged.Path()));
    }
    staged.Commit();
}

}  // namespace

QuantReport WriteRti(const std::string& path, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force) {
    const int T = info.terms;
    if (T != 4 && T != 9 && T != 16)
        throw Error(path + ": .rti holds 4, 9 or 16 HSH terms, not " + std::to_string(T));
    const auto range = Ranges(info, band, false);
    std::vector<float> scale(static_cast<size_t>(T)), bias(static_cast<size_t>(T));
    QuantReport q;
    for (int k = 0; k < T; ++k) {
        bias[size_t(k)] = range[size_t(k)].first;
        scale[size_t(k)] = std::max(range[size_t(k)].second - range[size_t(k)].first, 1e-12f);
        q.max_step = std::max(q.max_step, double(scale[size_t(k)]) / 255.0);
    }
    WriteStagedFile(path, force, [&](std::ostream& out) {
        out << "#HSH1.2\n" << ScreenlitComment(info) << "3\n" << info.width << " " << info.height << " 3\n" << T << " 2 1\n";
        for (float v : scale)
            PutFloat(out, v);
        for (float v : bias)
            PutFloat(out, v);
        // Rows top-down; per pixel T bytes of R, then G, then B.
        std::vector<uint8_t> row(size_t(info.width) * 3 * T);
        ForEachBand(info, band, [&](int, int rows, size_t px, const std::vector<float>& coeff) {
            for (int r = 0; r < rows; ++r) {
                for (int x = 0; x < info.width; ++x)
                    for (int c = 0; c < 3; ++c)
                        for (int k = 0; k < T; ++k) {
                            const float v = coeff[(size_t(k) * 3 + c) * px + size_t(r) * info.width + x];
                            row[(size_t(x) * 3 + c) * T + k] = Quantize((v - bias[size_t(k)]) / scale[size_t(k)] * 255.0, q);
                        }
                out.write(reinterpret_cast<const char*>(row.data()), std::streamsize(row.size()));
            }
        });
    });
    return q;
}

namespace {

// A PTM term's byte coding from its range (0..255 units): a = (byte − bias)·scale, bias an
// integer 0..255 that puts zero where the range needs it, the scale making both ends fit.
void PtmScaleBias(double mn, double mx, float& scale, int& bias, QuantReport& q) {
    int b = mx - mn > 0 ? int(std::lround(255.0 * std::max(0.0, -mn) / (mx - mn))) : 0;
    b = std::clamp(b, mn < 0 ? 1 : 0, mx > 0 ? 254 : 255);
    double sc = 1e-9;
    if (mx > 0) sc = std::max(sc, mx / (255 - b));
    if (mn < 0) sc = std::max(sc, -mn / b);
    bias = b;
    scale = float(sc * (1 + 1e-6));  // float rounding must not push an end out
    q.max_step = std::max(q.max_step, sc / 255.0);
}

// Luminance × colour of one pixel's per-channel coefficients C (c[(k·3 + ch)·px]): χ the
// principal direction of CᵀMC (the relit metric, power iteration from grey), clamped
// non-negative and scaled so that its largest is 1; L = Σ χ_c C_c / Σ χ_c², the least squares
// luminance for that colour.
void FactorLrgb(const float* c, size_t px, const Eigen::Matrix<double, 6, 6>& M, double L[6], double chi[3]) {
    Eigen::Matrix<double, 6, 3> C;
    for (int k = 0; k < 6; ++k)
        for (int ch = 0; ch < 3; ++ch)
            C(k, ch) = c[(size_t(k) * 3 + ch) * px];
    const Eigen::Matrix3d G = C.transpose() * M * C;
    Eigen::Vector3d v(1, 1, 1);
    for (int it = 0; it < 8; ++it) {
        const Eigen::Vector3d nv = G * v;
        const double n = nv.norm();
        if (!(n > 1e-30))
            break;
        v = nv / n;
    }
    if (v.sum() < 0)
        v = -v;
    v = v.cwiseMax(0.0);
    const double top = v.maxCoeff();
    if (!(top > 1e-12))
        v = Eigen::Vector3d(1, 1, 1);
    else
        v /= top;
    const Eigen::Matrix<double, 6, 1> l = C * v / v.squaredNorm();
    for (int k = 0; k < 6; ++k)
        L[k] = l[k];
    for (int ch = 0; ch < 3; ++ch)
        chi[ch] = v[ch];
}

}  // namespace

QuantReport WritePtm(const std::string& path, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force,
                     const PtmWriteOptions& opt) {
    if (info.terms != 6)
        throw Error(path + ": internal error: a PTM has 6 terms");
    if (opt.format != "rgb" && opt.format != "lrgb" && opt.format != "jpeg-lrgb")
        throw Error(path + ": PTM format '" + opt.format + "': expected rgb, lrgb or jpeg-lrgb");
    const bool lrgb = opt.format != "rgb", jpeg = opt.format == "jpeg-lrgb";
    if (jpeg && (opt.quality < 1 || opt.quality > 100))
        throw Error(path + ": JPEG quality " + std::to_string(opt.quality) + ": outside 1..100");
    if (jpeg && (opt.max_error < 0 || opt.max_error > 255))
        throw Error(path + ": overflow tolerance " + std::to_string(opt.max_error) + ": outside 0..255");
    // The relit metric of the PTM basis over the file's region (its lights and the hemisphere).
    RexrHeader mh = LegacyHeader("ptm", info.width, info.height);
    mh.basis = "ptm";
    mh.order = 2;
    mh.sampled_hull = info.sampled_hull;
    mh.sampled_cone_deg = info.sampled_cone_deg;
    mh.blend_width_deg = info.blend_width_deg;
    mh.light_directions = info.lights;
    const Eigen::Matrix<double, 6, 6> M = RelitMetric(mh);
    float scale[6];
    int bias[6];
    QuantReport q;
    if (lrgb) {
        double mn[6], mx[6];
        std::fill_n(mn, 6, INFINITY);
        std::fill_n(mx, 6, -INFINITY);
        ForEachBand(info, band, [&](int, int, size_t px, const std::vector<float>& coeff) {
            for (size_t p = 0; p < px; ++p) {
                double L[6], chi[3];
                FactorLrgb(&coeff[p], px, M, L, chi);
                for (int k = 0; k < 6; ++k) {
                    if (!std::isfinite(L[k]))
                        throw Error("a coefficient is not finite (term " + std::to_string(k) + ")");
                    mn[k] = std::min(mn[k], 255.0 * L[k]);
                    mx[k] = std::max(mx[k], 255.0 * L[k]);
                }
            }
        });
        for (int i = 0; i < 6; ++i)
            PtmScaleBias(mn[i], mx[i], scale[i], bias[i], q);
    } else {
        const auto range = Ranges(info, band, false);
        for (int i = 0; i < 6; ++i)
            PtmScaleBias(255.0 * range[size_t(i)].first, 255.0 * range[size_t(i)].second, scale[i], bias[i], q);
    }
    // RGB: three blocks R, G, B of a0..a5 per pixel; LRGB: planes a0..a5, R, G, B (JPEG) or
    // a0..a5 per pixel then R, G, B per pixel (raw). Rows bottom-up; held whole (18 or 9 bytes
    // a pixel).
    const size_t WH = size_t(info.width) * info.height;
    std::vector<uint8_t> blocks(jpeg ? 0 : WH * (lrgb ? 9 : 18));
    std::vector<std::vector<uint8_t>> planes(jpeg ? 9 : 0, std::vector<uint8_t>(jpeg ? WH : 0));
    double factor_sq = 0.0;
    ForEachBand(info, band, [&](int y0, int rows, size_t px, const std::vector<float>& coeff) {
        for (int r = 0; r < rows; ++r)
            for (int x = 0; x < info.width; ++x) {
                const size_t stored = size_t(info.height - 1 - (y0 + r)) * info.width + x;
                const size_t p = size_t(r) * info.width + x;
                if (!lrgb) {
                    for (int c = 0; c < 3; ++c)
                        for (int i = 0; i < 6; ++i) {
                            const double a = 255.0 * coeff[(size_t(i) * 3 + c) * px + p];
                            blocks[size_t(c) * WH * 6 + stored * 6 + i] = Quantize(a / scale[i] + bias[i], q);
                        }
                    continue;
                }
                double L[6], chi[3];
                FactorLrgb(&coeff[p], px, M, L, chi);
                for (int c = 0; c < 3; ++c) {
                    Eigen::Matrix<double, 6, 1> d;
                    for (int i = 0; i < 6; ++i)
                        d[i] = coeff[(size_t(i) * 3 + c) * px + p] - chi[c] * L[i];
                    factor_sq += d.dot(M * d);
                }
                uint8_t v[9];
                for (int i = 0; i < 6; ++i)
                    v[i] = Quantize(255.0 * L[i] / scale[i] + bias[i], q);
                for (int c = 0; c < 3; ++c)
                    v[6 + c] = Quantize(255.0 * chi[c], q);
                if (jpeg) {
                    for (int k = 0; k < 9; ++k)
                        planes[size_t(k)][stored] = v[k];
                } else {
                    std::copy(v, v + 6, &blocks[stored * 6]);
                    std::copy(v + 6, v + 9, &blocks[WH * 6 + stored * 3]);
                }
            }
    });
    if (lrgb)
        q.lrgb_rmse = 255.0 * std::sqrt(factor_sq / double(3 * WH));
    PtmJpegCoded coded;
    if (jpeg) {
        coded = EncodePtmJpegPlanes(planes, info.width, info.height, opt.quality, opt.max_error);
        q.overflow_records = coded.overflow_records;
        // What the JPEG coding changes in the relit image: per pixel and channel the difference
        // of the coefficients χ_c·a_k, raw bytes against decoded, in the relit metric.
        double sq = 0.0;
        for (size_t p = 0; p < WH; ++p)
            for (int c = 0; c < 3; ++c) {
                Eigen::Matrix<double, 6, 1> d;
                for (int i = 0; i < 6; ++i) {
                    auto coef = [&](const std::vector<std::vector<uint8_t>>& pl) {
                        return (double(pl[size_t(i)][p]) - bias[i]) * scale[i] / 255.0 * pl[size_t(6 + c)][p] / 255.0;
                    };
                    d[i] = coef(coded.decoded) - coef(planes);
                }
                sq += d.dot(M * d);
            }
        q.jpeg_rmse = 255.0 * std::sqrt(sq / double(3 * WH));
    }
    const char* format = !lrgb ? "PTM_FORMAT_RGB" : jpeg ? "PTM_FORMAT_JPEG_LRGB" : "PTM_FORMAT_LRGB";
    WriteStagedFile(path, force, [&](std::ostream& out) {
        out << "PTM_1.2\n" << format << "\n" << info.width << "\n" << info.height << "\n";
        char buf[64];
        for (int i = 0; i < 6; ++i) {
            std::snprintf(buf, sizeof buf, "%s%.9g", i ? " " : "", double(scale[i]));
            out << buf;
        }
        out << "\n";
        for (int i = 0; i < 6; ++i)
            out << (i ? " " : "") << bias[i];
        out << "\n";
        if (jpeg) {
            out << coded.header;
            out.write(reinterpret_cast<const char*>(coded.body.data()), std::streamsize(coded.body.size()));
        } else {
            out.write(reinterpret_cast<const char*>(blocks.data()), std::streamsize(blocks.size()));
        }
    });
    return q;
}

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
    }
    nlohmann::json j;
    j["width"] = info.width;
    j["height"] = info.height;
    j["format"] = "jpg";
    j["type"] = "hsh";
    j["colorspace"] = "rgb";
    j["nplanes"] = nplanes;
    j["quality"] = info.jpeg_quality;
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
