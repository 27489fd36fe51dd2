// SPDX-License-Identifier: MIT
// The band fit (fit_bands.h).
#include "fit_bands.h"

#include <algorithm>
#include <cmath>
#include <future>

#include "hsh_fit.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/relight.h"

namespace screenlit {
namespace fit_stages {

NodeProjections BuildNodeProjections(const LightField& field, const ModelChoice& choice, size_t N) {
    const int nodes = field.NodesX() * field.NodesY();
    NodeProjections np;
    np.P.resize(size_t(nodes));
    np.A.resize(size_t(nodes));
    np.QG.resize(size_t(nodes));
    const Eigen::MatrixXd lobe = LambertLobe(choice.order);
    for (int nd = 0; nd < nodes; ++nd) {
        const Vec3* v = field.Node(nd % field.NodesX(), nd / field.NodesX());
        std::vector<Vec3> d(N);
        Eigen::VectorXd k(N);
        for (size_t i = 0; i < N; ++i) {
            k(Eigen::Index(i)) = Length(v[i]);
            d[i] = v[i] / k(Eigen::Index(i));
        }
        const Eigen::MatrixXd A = BasisMatrix(d, choice.order);
        Eigen::MatrixXd Q;
        np.P[size_t(nd)] =
            (Projection(A, choice.order, choice.lambda, choice.mu, &Q) * k.cwiseInverse().asDiagonal()).cast<float>();
        np.A[size_t(nd)] = (k.asDiagonal() * A).cast<float>();
        np.QG[size_t(nd)] = (Q * lobe).cast<float>();
    }
    return np;
}

void AddCompactEncoder(NodeProjections& np, const CompactEncoder& enc) {
    const Eigen::Index K = enc.analysis.rows(), T = enc.analysis.cols() / 3;
    std::array<Eigen::MatrixXf, 3> D;  // K×T: the analysis rows' entries of channel c
    for (int c = 0; c < 3; ++c) {
        D[c].resize(K, T);
        for (Eigen::Index t = 0; t < T; ++t)
            D[c].col(t) = enc.analysis.col(t * 3 + c);
    }
    np.F.resize(np.P.size());
    np.FQG.resize(np.P.size());
    for (size_t nd = 0; nd < np.P.size(); ++nd)
        for (int c = 0; c < 3; ++c) {
            np.F[nd][c] = D[c] * np.P[nd];
            np.FQG[nd][c] = D[c] * np.QG[nd];
        }
}

std::vector<float> ClipLevels(const FitInputs& in) {
    std::vector<float> clip(in.N);
    for (size_t i = 0; i < in.N; ++i) {
        const double c = double(in.stack.ClipLevel(i));
        clip[i] = std::isfinite(c) ? float(c / in.set.lights[i].intensity) : 3e38f;
    }
    return clip;
}

void SubtractLobe(const std::vector<Vec3>& lights, const float ks[3], float e, Vec3 n, const float diffuse[3],
                  const float* clip, float* rgb, float* lobe) {
    for (size_t i = 0; i < lights.size(); ++i) {
        const double k = Length(lights[i]);
        const double s = k > 0.0 ? k * BlinnPhongLobe(n, lights[i] / k, e) : 0.0;
        const double d = std::max(0.0, Dot(n, lights[i]));
        for (int c = 0; c < 3; ++c) {
            float v = float(s * ks[c]);
            const float x = rgb[i * 3 + size_t(c)];
            if (clip && x >= clip[i])
                v = std::max(0.0f, std::min(v, float(x - diffuse[c] * d)));
            rgb[i * 3 + size_t(c)] -= v;
            if (lobe)
                lobe[i * 3 + size_t(c)] = v;
        }
    }
}

double SampleLobes(const std::vector<Vec3>& dirs, const std::vector<float>& clip, double noise,
                   const PixelSamples& signal, PixelSamples& choice, PixelSamples& basis, LobePrior& prior) {
    const size_t N = dirs.size();
    prior = LobePrior();
    // One pixel of a light-major PixelSamples as N×3, its lobe fitted (and subtracted, into `out`, when given).
    auto fit = [&](const PixelSamples& ps, size_t j, PixelSamples* out, std::vector<float>& rgb, PsWorkspace& pws,
                   GlossyWorkspace& gws) {
        rgb.resize(N * 3);
        for (size_t i = 0; i < N; ++i)
            std::copy_n(ps.Pixel(i, j), 3, &rgb[i * 3]);
        const LambertPixel lp = PhotometricStereo(dirs, rgb.data(), pws);
        GlossyPixel gp = FitGlossy(dirs, rgb.data(), clip.data(), lp, noise, gws, prior);
        if (!gp.lobe || !out)
            return gp;
        QuantizeLobe(gp.specular, gp.exponent, 0.0f);
        SubtractLobe(dirs, gp.specular, gp.exponent, gp.normal, gp.diffuse, clip.data(), rgb.data(), nullptr);
        for (size_t i = 0; i < N; ++i)
            std::copy_n(&rgb[i * 3], 3, &out->values[(i * out->n + j) * 3]);
        return gp;
    };
    const PixelSamples& sig = signal;
    std::vector<GlossyPixel> found(sig.n);
    ParallelFor(0, int64_t(sig.n), [&](int64_t j) {
        static thread_local std::vector<float> rgb;
        static thread_local PsWorkspace pws;
        static thread_local GlossyWorkspace gws;
        found[size_t(j)] = fit(sig, size_t(j), nullptr, rgb, pws, gws);
    });
    std::vector<const GlossyPixel*> all, unclipped;
    for (const GlossyPixel& g : found)
        if (g.lobe) {
            all.push_back(&g);
            if (!g.clipped_lobe)
                unclipped.push_back(&g);
        }
    const std::vector<const GlossyPixel*>& from = unclipped.size() >= 20 ? unclipped : all;
    auto median = [&](auto get) {
        std::vector<double> v;
        for (const GlossyPixel* g : from)
            v.push_back(get(*g));
        std::nth_element(v.begin(), v.begin() + ptrdiff_t(v.size() / 2), v.end());
        return v[v.size() / 2];
    };
    if (!from.empty()) {
        // The stored (predictive) exponents, each broadened by its normal's error: the prior decides
        // the lobes the samples cannot resolve, and for those the typical predictive width is the
        // better guess. Measured against the fitted exponents (the ones FitGlossy compares it with),
        // simulated: coin held-out 18.97 against 19.30 and 97.5 against 97.7 vs the unclipped truth;
        // glossy relief 10.24 against 10.25; the other scenes and the lion within 0.1 %.
        prior.exponent = median([](const GlossyPixel& g) { return double(g.exponent); });
        prior.specular =
            median([](const GlossyPixel& g) { return (double(g.specular[0]) + g.specular[1] + g.specular[2]) / 3.0; });
    }
    const double share = sig.n ? double(all.size()) / double(sig.n) : 0.0;
    if (share >= kLobeShare)
        for (PixelSamples* ps : {&choice, &basis})
            ParallelFor(0, int64_t(ps->n), [&](int64_t j) {
                static thread_local std::vector<float> rgb;
                static thread_local PsWorkspace pws;
                static thread_local GlossyWorkspace gws;
                fit(*ps, size_t(j), ps, rgb, pws, gws);
            });
    return share;
}

void BandFitter::Fit(const std::vector<float>& samples, int y0, int rows, RexrBand& band, RowSq* sq,
         std::vector<ShadowSample>& shadow) const {
    const bool compact = enc != nullptr;
    const bool lobes = hdr.has_reflectance;
    const int K = compact ? enc->model.components : 0;
    band.Resize(y0, rows, W, T, K, FitParts(compact, lobes));
    // The check's rows of this band, and where each one's samples go.
    const size_t nlights = check.lights.size(), per_row = size_t(check.PerRow(W));
    std::vector<size_t> first(size_t(rows), 0);
    size_t checked = 0;
    for (int r = 0; r < rows; ++r) {
        first[size_t(r)] = checked;
        checked += check.Row(y0 + r) ? 1 : 0;
    }
    shadow.assign(checked * per_row * nlights, ShadowSample());
    const size_t px = size_t(W) * rows, cols = px * 3;
    Eigen::Map<const RowMatrixF> M(samples.data(), Eigen::Index(N), Eigen::Index(cols));
    // One task per span of a row, not per row: a band's last rows would otherwise keep one core
    // while the other waits (a row of a 12 MP photo is ~10 ms of work, a span under 1 ms). Each
    // span's squared residuals are summed into its row afterwards, in span order: the same sums
    // as a row's own loop would make.
    const int spans = (W + span - 1) / span;
    std::vector<RowSq> part(size_t(rows) * size_t(spans));
    ParallelFor(0, int64_t(rows) * spans, [&](int64_t task) {
        const int r = int(task / spans), xs = int(task % spans) * span;
        // Per-thread workspaces, kept across rows and bands: fresh multi-megabyte buffers per
        // row cost an mmap, page faults and zeroing each time.
        static thread_local std::vector<Vec3> lights;
        static thread_local PsWorkspace ws;
        static thread_local std::vector<float> blk;  // the span's samples, pixel-major: [x][light][channel]
        static thread_local BlendedProjection bp;
        static thread_local Eigen::MatrixXf C, R, AC, G[3], Pl, Zh, Ch;
        static thread_local RowMatrixF Ls;  // the span's lobes as M holds samples: N × (sw·3)
        static thread_local std::vector<float> chis, pv, lobe;
        static thread_local std::vector<LambertPixel> lps;
        static thread_local GlossyWorkspace gws;
        double l_fit = 0.0, l_full = 0.0, l_added = 0.0;
        const bool measure = (y0 + r) % kMeasureRows == 0;  // the fit's own errors
        {
            const int sw = std::min(span, W - xs);
            const double cx = xs + 0.5 * sw, cy = y0 + r + 0.5;
            bp.Blend(np, field, cx, cy, !compact || measure, compact);
            field.VectorsAt(cx, cy, lights);
            const Eigen::Index c0 = (Eigen::Index(r) * W + xs) * 3, nc = Eigen::Index(sw) * 3;
            if (!compact || measure)
                C.noalias() = bp.P * M.middleCols(c0, nc);  // T × (sw·3)
            if (compact)
                for (int c = 0; c < 3; ++c) {
                    // The samples of channel c: every third column of the span.
                    Eigen::Map<const RowMatrixF, 0, Eigen::Stride<Eigen::Dynamic, 3>> Mc(
                        samples.data() + size_t(c0) + c, Eigen::Index(N), sw,
                        Eigen::Stride<Eigen::Dynamic, 3>(Eigen::Index(cols), 3));
                    G[c].noalias() = bp.F[c] * Mc;  // K × sw
                }
            // Transpose once per span so that each pixel's N samples are contiguous
            // (gathering them from N photo rows per pixel thrashes the cache).
            blk.resize(size_t(sw) * N * 3);
            for (size_t i = 0; i < N; ++i) {
                const float* src = &samples[i * cols + size_t(c0)];
                for (int xx = 0; xx < sw; ++xx)
                    for (int c = 0; c < 3; ++c)
                        blk[(size_t(xx) * N + i) * 3 + c] = src[xx * 3 + c];
            }
            if (compact) {
                Pl.resize(K, sw);
                chis.resize(size_t(sw) * 3);
            }
            // First pass: each pixel's normal and albedo — photometric stereo, and where the
            // photos show a highlight the lobe fitted with them — the normal as the file holds it
            // and the lobe subtracted from the pixel's samples, so that the HSH models the rest.
            lps.resize(size_t(sw));
            PhotometricStereoBatch(lights, blk.data(), size_t(sw), ws, lps.data());  // eight pixels a step
            bool span_lobes = false;
            GlossyPixel prev;  // the span's previous pixel: the next one's first start
            for (int xx = 0; xx < sw; ++xx) {
                const size_t p = size_t(r) * W + xs + xx;
                float* pix = &blk[size_t(xx) * N * 3];
                LambertPixel lp = lps[size_t(xx)];
                GlossyPixel gp;
                if (lobes) {
                    gp = FitGlossy(lights, pix, clip.data(), lp, noise_floor, gws, lobe_prior, &prev);
                    prev = gp;
                    if (gp.fitted) {  // the joint fit's normal and diffuse albedo, with a lobe kept or not
                        lp.normal = gp.normal;
                        std::copy_n(gp.diffuse, 3, lp.albedo);
                        lp.sigma_deg = gp.sigma_deg;
                    }
                }
                // The confidence as the file holds it: steps of 1/32 (0.19 bytes a pixel at 12 MP
                // against 0.47 for 1/256; a weight needs no finer).
                const double rho_y = (double(lp.albedo[0]) + lp.albedo[1] + lp.albedo[2]) / 3.0;
                const float conf = std::round(NormalConfidence(lp.sigma_deg, rho_y, noise_floor) * 32.0f) / 32.0f;
                band.confidence[p] = conf;
                float nq[3] = {float(lp.normal.x), float(lp.normal.y), float(lp.normal.z)};
                if (compact) {  // as the file holds it (FinishCompactBand is told so)
                    const float base = enc->model.normal_step;
                    // A lobe's highlight moves twice as far as its normal: those keep the finest step.
                    QuantizeNormal(nq, gp.lobe ? base : NormalStepForConfidence(conf, base), base);
                }
                for (int a = 0; a < 3; ++a)
                    band.normal[size_t(a) * px + p] = nq[a];
                if (lobes) {
                    const Vec3 stored(nq[0], nq[1], nq[2]);  // the lobe as readers will evaluate it
                    float ks[3] = {gp.specular[0], gp.specular[1], gp.specular[2]}, e = gp.lobe ? gp.exponent : 0.0f;
                    QuantizeLobe(ks, e, compact ? enc->model.albedo_step : 0.0f);
                    for (int c = 0; c < 3; ++c)
                        band.reflectance[size_t(c) * px + p] = ks[c];
                    band.reflectance[3 * px + p] = e;
                    if (e > 0.0f) {
                        // The lobe of the stored values (what a reader adds back), out of the samples.
                        if (!span_lobes) {
                            Ls.setZero(Eigen::Index(N), Eigen::Index(sw) * 3);
                            span_lobes = true;
                        }
                        lobe.resize(N * 3);
                        SubtractLobe(lights, ks, e, stored, lp.albedo, clip.data(), pix, lobe.data());
                        for (size_t i = 0; i < N; ++i)
                            for (int c = 0; c < 3; ++c)
                                Ls(Eigen::Index(i), Eigen::Index(xx) * 3 + c) = lobe[i * 3 + size_t(c)];
                    }
                }
                lps[size_t(xx)] = lp;
            }
            if (span_lobes) {  // the projections of the samples less the lobes
                if (!compact || measure)
                    C.noalias() -= bp.P * Ls;
                if (compact)
                    for (int c = 0; c < 3; ++c) {
                        Eigen::Map<const RowMatrixF, 0, Eigen::Stride<Eigen::Dynamic, 3>> Lc(
                            Ls.data() + c, Eigen::Index(N), sw, Eigen::Stride<Eigen::Dynamic, 3>(Ls.cols(), 3));
                        G[c].noalias() -= bp.F[c] * Lc;
                    }
            }
            // Second pass: the coefficients (or planes) and the preview.
            for (int xx = 0; xx < sw; ++xx) {
                const size_t p = size_t(r) * W + xs + xx;
                const LambertPixel& lp = lps[size_t(xx)];
                const Eigen::Vector3f n(float(lp.normal.x), float(lp.normal.y), float(lp.normal.z));
                if (mu > 0.0 && (!compact || measure)) {  // the penalty pulls towards the pixel's lobe
                    const Eigen::VectorXf g = bp.QG * n;
                    for (int c = 0; c < 3; ++c)
                        C.col(xx * 3 + c) += g * lp.albedo[c];
                }
                if (!compact) {
                    for (int c = 0; c < 3; ++c) {
                        band.albedo[size_t(c) * px + p] = lp.albedo[c];
                        double pv = 0.0;
                        for (int k = 0; k < T; ++k) {
                            const float v = C(k, xx * 3 + c);
                            band.coeff[(size_t(k) * 3 + c) * px + p] = v;
                            pv += bdef[size_t(k)] * v;
                        }
                        band.preview[size_t(c) * px + p] = float(pv);
                    }
                    if (lobes) {  // the preview is relit: the lobe under the default light too
                        float add[3] = {0, 0, 0};
                        AddLobe(band, p, hdr.default_light, 1.0, add);
                        for (int c = 0; c < 3; ++c)
                            band.preview[size_t(c) * px + p] += add[c];
                    }
                    continue;
                }
                // Compact: the albedo as stored, the colour it gives, and the planes
                // p = Σ_c (F_c·I_c + FQG_c·n·ρ_c)/χ_c − offset, quantised as stored.
                const CompactModel& cm = enc->model;
                float rho[3], chi[3];
                for (int c = 0; c < 3; ++c) {
                    rho[c] = QuantizeToStep(lp.albedo[c], cm.albedo_step);
                    band.albedo[size_t(c) * px + p] = rho[c];
                }
                ChromaFactors(rho[0], rho[1], rho[2], cm.chroma_epsilon, chi);
                pv.resize(size_t(K));
                for (int k = 0; k < K; ++k) {
                    double v = -enc->offset(k);
                    for (int c = 0; c < 3; ++c) {
                        double g = G[c](k, xx);
                        if (mu > 0.0)
                            g += double(bp.FQG[c].row(k).dot(n)) * lp.albedo[c];
                        v += g / chi[c];
                    }
                    pv[size_t(k)] = float(v);
                }
                TruncatePlanes(*enc, pv.data());
                for (int k = 0; k < K; ++k) {
                    const float q = QuantizeToStep(pv[size_t(k)], cm.step);
                    band.planes[size_t(k) * px + p] = q;
                    Pl(k, xx) = q;
                }
                for (int c = 0; c < 3; ++c)
                    chis[size_t(xx) * 3 + c] = chi[c];
            }
            if (check.Row(y0 + int(r)))
                for (int xx = 0; xx < sw; ++xx) {
                    const int x = xs + xx;
                    if (x % check.stride != 0)
                        continue;
                    // The photo at the check's lights and Lambert without shadows, from the
                    // normal and albedo as the file holds them (what relit will use).
                    const size_t p = size_t(r) * W + size_t(x);
                    const Vec3 nn(band.normal[p], band.normal[px + p], band.normal[2 * px + p]);
                    const double rho = (double(band.albedo[p]) + band.albedo[px + p] + band.albedo[2 * px + p]) / 3.0;
                    ShadowSample* out = &shadow[((first[size_t(r)] * per_row) + size_t(x / check.stride)) * nlights];
                    for (size_t m = 0; m < nlights; ++m) {
                        const size_t i = size_t(check.lights[m]);
                        const float* v = &blk[(size_t(xx) * N + i) * 3];
                        out[m].photo = (v[0] + v[1] + v[2]) / 3.0f;
                        out[m].lambert = float(rho * std::max(0.0, Dot(nn, lights[i])));
                        const Vec3 d = Normalize(lights[i]);
                        out[m].dir[0] = float(d.x);
                        out[m].dir[1] = float(d.y);
                        out[m].dir[2] = float(d.z);
                    }
                }
            if (!measure)
                return;
            AC.noalias() = bp.A * C;  // the full model relit at the photos' lights
            if (span_lobes)
                AC += Ls;  // and its lobes
            l_full += (AC - M.middleCols(c0, nc)).squaredNorm();
            if (compact) {
                // The stored model's coefficients: χ_c·(mean + basis·p), laid out as C.
                const CompactModel& cm = enc->model;
                Eigen::Map<const Eigen::VectorXf> mean(cm.mean.data(), 3 * T);
                Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>> B(
                    cm.basis.data(), 3 * T, K);
                Zh.noalias() = B * Pl;  // 3T × sw
                Ch.resize(T, nc);
                for (int xx = 0; xx < sw; ++xx)
                    for (int t = 0; t < T; ++t)
                        for (int c = 0; c < 3; ++c)
                            Ch(t, xx * 3 + c) = chis[size_t(xx) * 3 + c] * (Zh(t * 3 + c, xx) + mean(t * 3 + c));
                R.noalias() = bp.A * Ch;  // the stored model, relit at the photos' lights
                if (span_lobes)
                    R += Ls;
                l_added += (R - AC).squaredNorm();
                l_fit += (R - M.middleCols(c0, nc)).squaredNorm();
            }
        }
        part[size_t(task)] = RowSq{l_fit, l_full, l_added};
    });
    for (int r = 0; r < rows; ++r) {
        double l_fit = 0.0, l_full = 0.0, l_added = 0.0;
        for (int k = 0; k < spans; ++k) {
            const RowSq& q = part[size_t(r) * size_t(spans) + size_t(k)];
            l_fit += q.fit;
            l_full += q.full;
            l_added += q.added;
        }
        if (!compact)
            l_fit = l_full;
        sq[r] = RowSq{l_fit, l_full, l_added};
    }
    if (compact)
        FinishCompactBand(hdr, band, true);  // every value quantised above: the preview from them
}

void FitBands(FitInputs& in, const BandFitter& fitter, SampleBuf bufs[2], int ya, int yb, std::vector<RowSq>& sq,
              const BandSink& sink, const ProgressFn& progress) {
    sq.assign(size_t(yb - ya), RowSq{});
    RexrBand bands[2];
    std::vector<ShadowSample> shadow[2];
    std::future<void> reading, writing;
    size_t done_rows = 0;
    int k = 0;
    for (int y0 = ya; y0 < yb; y0 += in.band_rows, ++k) {
        const int rows = std::min(in.band_rows, yb - y0);
        if (reading.valid())
            reading.get();
        const std::vector<float>& samples = bufs[k % 2].samples;
        if (y0 + rows < yb) {
            const int y1 = y0 + rows, rows1 = std::min(in.band_rows, yb - y1);
            SampleBuf& nb = bufs[(k + 1) % 2];
            reading = std::async(std::launch::async, [&in, &nb, y1, rows1] { in.ReadBand(nb, y1, rows1); });
        }
        RexrBand& band = bands[k % 2];
        std::vector<ShadowSample>& band_shadow = shadow[k % 2];
        RowSq* band_sq = &sq[size_t(y0 - ya)];
        fitter.Fit(samples, y0, rows, band, band_sq, band_shadow);
        if (writing.valid())
            writing.get();
        writing = std::async(std::launch::async,
                             [&sink, &band, band_sq, &band_shadow] { sink(band, band_sq, band_shadow); });
        done_rows += size_t(rows);
        if (progress)
            progress(done_rows, size_t(yb - ya));
    }
    if (writing.valid())
        writing.get();
}

// Copies rows [from, from + n) of `src` to rows [to, to + n) of `dst` (same width and parts),
// plane by plane (a band's vectors are planar: [plane][row][x]).
void CopyRows(const RexrBand& src, int from, RexrBand& dst, int to, int n) {
    const size_t W = size_t(src.width);
    for (auto [s, d] : {std::pair{&src.coeff, &dst.coeff}, {&src.planes, &dst.planes}, {&src.normal, &dst.normal},
                        {&src.albedo, &dst.albedo}, {&src.preview, &dst.preview}, {&src.confidence, &dst.confidence},
                        {&src.reflectance, &dst.reflectance}}) {
        if (s->empty())
            continue;
        const size_t planes = s->size() / (size_t(src.rows) * W);
        for (size_t k = 0; k < planes; ++k)
            std::copy_n(s->begin() + ptrdiff_t((k * size_t(src.rows) + size_t(from)) * W), size_t(n) * W,
                        d->begin() + ptrdiff_t((k * size_t(dst.rows) + size_t(to)) * W));
    }
}

// The fit statistics from every row's squared residuals, summed in row order.
void AddRowStats(const std::vector<RowSq>& sq, size_t photos, int W, int H, FitReport& rep) {
    double fit = 0.0, full = 0.0, added = 0.0;
    for (const RowSq& r : sq) {
        fit += r.fit;
        full += r.full;
        added += r.added;
    }
    const double measured = double(photos) * W * double((H + kMeasureRows - 1) / kMeasureRows) * 3;
    rep.rmse = 255.0 * std::sqrt(fit / measured);
    rep.full_rmse = 255.0 * std::sqrt(full / measured);
    rep.compact_rmse_added = 255.0 * std::sqrt(added / measured);
}

}  // namespace fit_stages
}  // namespace screenlit
