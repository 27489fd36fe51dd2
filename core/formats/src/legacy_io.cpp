// SPDX-License-Identifier: MIT
// What the RTI files' readers and writers share (legacy_io.h), opening any relightable by its
// first bytes, and the Lambertian part derived from a model that stores none. Every count and
// size in a header is checked against the file's real length before anything is allocated.
#include "legacy_io.h"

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
using namespace legacy_io;

namespace legacy_io {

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


}  // namespace legacy_io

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


}  // namespace screenlit
