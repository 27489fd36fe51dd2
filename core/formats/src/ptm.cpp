// SPDX-License-Identifier: MIT
// .ptm (PTM 1.1/1.2: RGB, LRGB and their JPEG-compressed variants): the reader and the writer.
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


}  // namespace screenlit
