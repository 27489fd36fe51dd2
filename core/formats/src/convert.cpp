// SPDX-License-Identifier: MIT
#include "screenlit/convert.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "compact_basis.h"
#include "parallel.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/image_io.h"
#include "screenlit/relight.h"
#include "screenlit/sampled_region.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace fs = std::filesystem;

RelightableFormat OutputFormatFor(const std::string& path) {
    const std::string ext = LowercaseExtension(path);
    if (ext == ".rexr") return RelightableFormat::Rexr;
    if (ext == ".rti") return RelightableFormat::Rti;
    if (ext == ".ptm") return RelightableFormat::Ptm;
    if (ext.empty()) return RelightableFormat::RelightWeb;
    throw Error(path + ": unknown output format '" + ext + "' (.rexr, .rti, .ptm, or a folder for relight's web format)");
}

namespace {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The sRGB curve continued beyond [0, 1] (linear below 0, the power law above 1): the refit
// follows a smooth function and the viewer's own clamp to 0..255 does the clipping, instead
// of 16 terms chasing the kink of a clipped highlight.
double SrgbEncodeExtended(double v) { return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055; }

// Maps source bands to target coefficients: exact copy (zero-padded) or a weighted
// least-squares refit of the target basis to the relit, re-encoded source.
class ModelMap {
public:
    // `bake`: the source's lobes (its reflectance layer) go into the refit, for a target without one.
    ModelMap(const RexrHeader& src, const RexrHeader& dst, bool exact, bool bake)
        : m_src(src), m_dst(dst), m_exact(exact), m_bake(bake) {
        if (exact)
            return;
        // Fibonacci directions over the hemisphere up to 85° from the zenith (≈ 1.4° apart).
        const int N = 400;
        const double zmin = std::cos(85.0 * kPi / 180.0);
        for (int i = 0; i < N; ++i) {
            const double z = 1.0 - (1.0 - zmin) * (i + 0.5) / N, r = std::sqrt(1 - z * z);
            const double phi = i * kPi * (3.0 - std::sqrt(5.0));
            m_dirs.push_back(Vec3(r * std::cos(phi), r * std::sin(phi), z));
        }
        const int D = int(m_dirs.size()), Ts = src.Terms(), Tt = dst.Terms();
        m_A.resize(D, Ts);
        RowMat B(D, Tt);
        Eigen::VectorXd W(D);
        std::vector<double> w(size_t(std::max(Ts, Tt)));
        for (int d = 0; d < D; ++d) {
            ModelBasis(src, m_dirs[size_t(d)], w.data());
            for (int k = 0; k < Ts; ++k)
                m_A(d, k) = w[size_t(k)];
            ModelBasis(dst, m_dirs[size_t(d)], w.data());
            for (int k = 0; k < Tt; ++k)
                B(d, k) = w[size_t(k)];
            m_alpha.push_back(BlendAlpha(src, m_dirs[size_t(d)]));
            // The sampled region, where the source is trusted, counts 20× more than the
            // blend towards Lambert beyond it (which the refit then follows loosely).
            W(d) = m_alpha.back() > 0.0 ? 0.05 : 1.0;
        }
        const Eigen::MatrixXd BtW = B.transpose() * W.asDiagonal();
        Eigen::MatrixXd N2 = BtW * B;
        N2.diagonal().array() += 1e-7 * N2.trace() / Tt;
        m_P = N2.ldlt().solve(BtW);
        m_B = B;
    }
    int Directions() const { return int(m_dirs.size()); }
    int InsideDirections() const { return int(std::count(m_alpha.begin(), m_alpha.end(), 0.0)); }

    // coeff_out [Tt][3][px] from the source band.
    // sq_err (optional): squared errors summed over [0] the directions inside the sampled
    // region and [1] all directions.
    void Map(const RexrBand& b, std::vector<float>& out, double* sq_err) const {
        const int Ts = b.terms, Tt = m_dst.Terms();
        const size_t px = b.Pixels();
        out.assign(size_t(Tt) * 3 * px, 0.0f);
        if (m_exact) {
            std::copy(b.coeff.begin(), b.coeff.begin() + std::ptrdiff_t(size_t(std::min(Ts, Tt)) * 3 * px), out.begin());
            return;
        }
        const bool src_disp = m_src.DisplayEncoded(), dst_disp = m_dst.DisplayEncoded();
        const int D = Directions();
        const int64_t chunks = int64_t((px + 255) / 256);
        std::vector<double> err(size_t(chunks) * 2, 0.0);
        ParallelFor(0, chunks, [&](int64_t ch) {
            const size_t p0 = size_t(ch) * 256, n = std::min<size_t>(256, px - p0);
            RowMat C(Ts, 3 * n);
            for (int k = 0; k < Ts; ++k)
                for (int c = 0; c < 3; ++c)
                    for (size_t i = 0; i < n; ++i)
                        C(k, Eigen::Index(c * n + i)) = b.coeff[(size_t(k) * 3 + c) * px + p0 + i];
            RowMat V = m_A * C;  // D × 3n: the source relit at every direction
            const bool lobes = m_bake && b.reflectance.size() == 4 * px;
            std::vector<float> lob(lobes ? 3 * n : 0);
            for (int d = 0; d < D; ++d) {
                const double a = m_alpha[size_t(d)];
                const Vec3 l = m_dirs[size_t(d)];
                if (lobes) {  // the lobe, added to the blend (as relit adds it), before any clamp or encoding
                    std::fill(lob.begin(), lob.end(), 0.0f);
                    for (size_t i = 0; i < n; ++i) {
                        float add[3] = {0, 0, 0};
                        AddLobe(b, p0 + i, l, 1.0, add);
                        for (int c = 0; c < 3; ++c)
                            lob[size_t(c) * n + i] = add[c];
                    }
                }
                for (int c = 0; c < 3; ++c)
                    for (size_t i = 0; i < n; ++i) {
                        double& v = V(d, Eigen::Index(c * n + i));
                        if (a > 0) {
                            const size_t p = p0 + i;
                            const double ndl = std::max(
                                0.0, b.normal[p] * l.x + b.normal[px + p] * l.y + b.normal[2 * px + p] * l.z);
                            v = (1 - a) * v + a * b.albedo[size_t(c) * px + p] * ndl;
                        }
                        if (lobes)
                            v += lob[size_t(c) * n + i];
                        if (src_disp)
                            v = std::clamp(v, 0.0, 1.0);  // what the viewers show
                        if (src_disp != dst_disp)
                            v = dst_disp ? SrgbEncodeExtended(v) : SrgbToLinear(float(std::clamp(v, 0.0, 1.0)));
                    }
            }
            const RowMat Ct = m_P * V;
            // The error as displayed: a display-encoded target is clamped by its viewers.
            const RowMat R = dst_disp ? RowMat((m_B * Ct).cwiseMax(0.0).cwiseMin(1.0) - V.cwiseMax(0.0).cwiseMin(1.0))
                                      : RowMat(m_B * Ct - V);
            err[size_t(ch) * 2 + 1] = R.squaredNorm();
            for (int d = 0; d < D; ++d)
                if (m_alpha[size_t(d)] == 0.0)
                    err[size_t(ch) * 2] += R.row(d).squaredNorm();
            for (int k = 0; k < Tt; ++k)
                for (int c = 0; c < 3; ++c)
                    for (size_t i = 0; i < n; ++i)
                        out[(size_t(k) * 3 + c) * px + p0 + i] = float(Ct(k, Eigen::Index(c * n + i)));
        });
        if (sq_err)
            for (size_t i = 0; i < err.size(); ++i)
                sq_err[i % 2] += err[i];
    }

private:
    const RexrHeader &m_src, &m_dst;
    bool m_exact, m_bake;
    std::vector<Vec3> m_dirs;
    std::vector<double> m_alpha;
    RowMat m_A, m_B;
    Eigen::MatrixXd m_P;
};

std::string EncodingOf(const RexrHeader& h) { return h.DisplayEncoded() ? "srgb" : "linear"; }

}  // namespace

ConvertReport Convert(const std::string& in, const std::string& out, const ConvertOptions& opt) {
    ConvertReport rep;
    rep.from = DetectRelightableFormat(in);
    rep.to = OutputFormatFor(out);
    RefuseToOverwriteInput(out, {in});
    std::unique_ptr<RelightableReader> reader = OpenRelightable(in);
    const RexrHeader& src = reader->Header();
    if (!opt.encoding.empty() && opt.encoding != "srgb" && opt.encoding != "linear")
        throw Error("--encoding " + opt.encoding + ": expected srgb or linear");
    if (opt.order < 0 || opt.order > kMaxHshOrder)
        throw Error("--order " + std::to_string(opt.order) + ": outside 1.." + std::to_string(kMaxHshOrder));
    rep.in_encoding = EncodingOf(src);
    rep.out_encoding = !opt.encoding.empty() ? opt.encoding : rep.to == RelightableFormat::Rexr ? rep.in_encoding : "srgb";

    RexrHeader dst = src;
    dst.format = RelightableFormatName(rep.to);
    dst.color_space = rep.out_encoding == "srgb" ? "sRGB" : "lin_rec709";
    const bool src_hsh = src.basis == "hsh-rti";
    if (rep.to == RelightableFormat::Ptm) {
        dst.basis = "ptm";
        dst.order = 2;
        if (opt.order)
            throw Error("--order: a .ptm has its own biquadratic basis (6 terms)");
    } else if (src.Tabulated() && rep.to == RelightableFormat::Rexr && !opt.order) {
        // relight's PCA basis goes into the .rexr as it is (docs/format.md): no HSH holds its
        // RBF plateaus. Its terms are not HSH's, so no compact layout (a refit: --order N).
        rep.kept_basis = true;
    } else {
        dst.basis = "hsh-rti";
        dst.table = TabulatedLightBasis();
        const int cap = rep.to == RelightableFormat::Rti ? 3 : rep.to == RelightableFormat::RelightWeb ? 2 : kMaxHshOrder;
        // A refit into display encoding is less smooth than the linear model: give it the
        // format's most terms. Exact copies keep the source's order.
        const bool refit = !src_hsh || rep.in_encoding != rep.out_encoding;
        int order = opt.order ? opt.order : refit ? cap : src.order;
        if (opt.order && opt.order > cap)
            throw Error("--order " + std::to_string(opt.order) + ": " + RelightableFormatName(rep.to) +
                        " holds HSH orders up to " + std::to_string(cap));
        dst.order = std::min(order, cap);
    }
    // A source's lobes (version 3) stay in a .rexr of the same encoding; any other target gets
    // them baked into its refitted model (its coefficients alone are what the lobes leave).
    const bool keep_lobes = src.has_reflectance && rep.to == RelightableFormat::Rexr && rep.in_encoding == rep.out_encoding;
    const bool bake = src.has_reflectance && !keep_lobes;
    dst.has_reflectance = keep_lobes;
    rep.exact = ((src_hsh && dst.basis == "hsh-rti" && dst.order >= src.order) || rep.kept_basis) &&
                rep.in_encoding == rep.out_encoding && !bake;
    rep.in_terms = src.Terms();
    rep.width = src.width;
    rep.height = src.height;
    rep.out_terms = dst.Terms();
    const ModelMap map(src, dst, rep.exact, bake);
    const unsigned lobe_part = src.has_reflectance ? kPartReflectance : 0u;
    rep.refit_directions = rep.exact ? 0 : map.Directions();
    double sq[2] = {0.0, 0.0};
    uint64_t samples = 0;  // pixel-channels

    if (rep.to == RelightableFormat::Rexr) {
        // Keep the fitted normal and albedo where the values keep their meaning; otherwise
        // derive them (and the preview) from the new model.
        const bool keep_lambert = src.format == "rexr" && rep.in_encoding == rep.out_encoding;
        if (opt.layout != "compact" && opt.layout != "full")
            throw Error("--layout: expected compact or full, got '" + opt.layout + "'");
        dst.float_coefficients = src.float_coefficients;
        dst.layout = rep.kept_basis ? "full" : opt.layout;
        rep.layout = dst.layout;
        // One band of the target model: coefficients, normal, albedo (and preview).
        RexrBand sb;
        // A height layer (screenlit shape --store) goes along unchanged; so do the normals'
        // confidence and the cast shadows where the normals are kept.
        dst.has_height = src.has_height;
        dst.has_confidence = keep_lambert && src.has_confidence;
        std::vector<uint8_t> shadow_codes;
        const bool shadows = keep_lambert ? CopyCastShadows(*reader, dst, shadow_codes) : false;
        if (!keep_lambert) {
            dst.horizon_azimuths = 0;
            dst.cast_shadows.clear();
        }
        const unsigned extra = (src.has_height ? kPartHeight : 0u) | (dst.has_confidence ? kPartConfidence : 0u);
        auto target_band = [&](int y0, int rows, RexrBand& tb, int components, double* err) {
            reader->ReadBand(y0, rows, sb, kPartAll | extra | lobe_part);
            tb.Resize(y0, rows, src.width, dst.Terms(), components,
                      kPartAll | kPartPlanes | extra | (keep_lobes ? kPartReflectance : 0u));
            if (keep_lobes)
                tb.reflectance = sb.reflectance;
            if (src.has_height)
                tb.height = sb.height;
            if (dst.has_confidence)
                tb.confidence = sb.confidence;
            map.Map(sb, tb.coeff, err);
            if (keep_lambert) {
                tb.normal = sb.normal;
                tb.albedo = sb.albedo;
                FillPreview(dst, tb);
            } else {
                DeriveLambertian(dst, tb);
            }
        };
        std::unique_ptr<CompactEncoder> enc;
        Eigen::MatrixXd metric;
        if (dst.Compact()) {
            // Pass 1: the basis from up to 16384 pixels spread over the image (as fit does).
            const int T = dst.Terms(), Dm = 3 * T;
            const size_t total = size_t(src.width) * src.height, n = std::min<size_t>(total, 16384);
            const float eps = CompactModel().chroma_epsilon;
            std::vector<float> z(n * size_t(Dm));
            size_t j = 0;
            RexrBand tb;
            for (int y0 = 0; y0 < src.height && j < n; y0 += 64) {
                const int rows = std::min(64, src.height - y0);
                target_band(y0, rows, tb, 0, nullptr);
                const size_t px = tb.Pixels(), first = size_t(y0) * src.width;
                for (; j < n; ++j) {
                    const size_t p = size_t((j + 0.5) * double(total) / double(n));
                    if (p >= first + px)
                        break;
                    const size_t q = p - first;
                    float chi[3];
                    ChromaFactors(tb.albedo[q], tb.albedo[px + q], tb.albedo[2 * px + q], eps, chi);
                    for (int t = 0; t < T; ++t)
                        for (int c = 0; c < 3; ++c)
                            z[j * Dm + size_t(t) * 3 + c] = tb.coeff[(size_t(t) * 3 + c) * px + q] / chi[c];
                }
            }
            metric = RelitMetric(dst);
            const CompactPca pca = ComputeCompactPca(metric, z, j, T);
            // No photos here: the source's own fit error (or 1 on the 0–255 scale) sets the
            // tolerances, and the whole tail counts as signal.
            const double e = src.fit_rmse > 0.0 ? src.fit_rmse : 1.0;
            const int K = ChooseComponents(TruncationTail(pca, nullptr), e, std::min(Dm, kDefaultMaxComponents));
            enc = std::make_unique<CompactEncoder>(MakeCompactEncoder(pca, K, QuantizationError(e), eps, z, j));
            dst.compact = enc->model;
            rep.components = K;
        }
        RexrWriter writer(out, dst, opt.force);
        if (shadows)
            writer.SetCastShadows(std::move(shadow_codes), dst.cast_shadows);
        RexrBand tb;
        double added = 0.0;
        for (int y0 = 0; y0 < src.height; y0 += 64) {
            const int rows = std::min(64, src.height - y0);
            target_band(y0, rows, tb, enc ? enc->model.components : 0, sq);
            samples += uint64_t(tb.Pixels()) * 3;
            if (enc)
                added += EncodeCompactBand(*enc, dst, metric, tb);
            writer.WriteBand(tb);
        }
        if (enc)
            rep.compact_rmse_added = 255.0 * std::sqrt(added / double(samples));
        writer.SetFitRmse(dst.fit_rmse);
        writer.SetCompactRmse(rep.compact_rmse_added);
        writer.Finish();
    } else {
        LegacyWriteInfo info;
        info.width = src.width;
        info.height = src.height;
        info.terms = dst.Terms();
        info.color_space = dst.color_space;
        info.sampled_hull = src.sampled_hull;
        info.sampled_cone_deg = src.sampled_cone_deg;
        info.blend_width_deg = src.blend_width_deg;
        info.default_light = src.default_light;
        info.lights = src.light_directions;
        info.deepzoom = opt.deepzoom;
        RexrBand sb;
        bool counting = true;  // the first pass (ranges) accumulates the refit error
        const CoeffBandFn band = [&](int y0, int rows, std::vector<float>& coeff) {
            if (y0 == 0 && samples)
                counting = false;
            reader->ReadBand(y0, rows, sb, kPartAll | lobe_part);
            map.Map(sb, coeff, counting ? sq : nullptr);
            if (counting)
                samples += uint64_t(sb.Pixels()) * 3;
        };
        if (rep.to == RelightableFormat::Rti)
            rep.quant = WriteRti(out, info, band, opt.force);
        else if (rep.to == RelightableFormat::Ptm)
            rep.quant = WritePtm(out, info, band, opt.force, opt.ptm);
        else
            rep.quant = WriteRelightWeb(out, info, band, opt.force);
    }
    if (!rep.exact && samples) {
        rep.refit_rmse = 255.0 * std::sqrt(sq[1] / double(samples * map.Directions()));
        rep.refit_inside_directions = map.InsideDirections();
        if (rep.refit_inside_directions)
            rep.refit_rmse_inside = 255.0 * std::sqrt(sq[0] / double(samples * rep.refit_inside_directions));
    }
    return rep;
}

}  // namespace screenlit
