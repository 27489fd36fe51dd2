// SPDX-License-Identifier: MIT
// The fit of a capture, stage by stage (FitCapture at the end reads as the list of them):
//   1. check the request and open the photos (FitInputs)
//   2. read the pixels the choices look at (ReadModelSample), choose order, λ, μ (model_choice)
//   3. near field: the object's height on a coarse grid (height_grid), the light field on it
//   4. one projection per light-field node (BuildNodeProjections)
//   5. compact layout: the image's basis, K and steps (BuildCompactLayout, compact_basis)
//   6. the band pipeline: read band k+1 while band k is fitted and band k−1 written (FitBands)
#include "screenlit/fit.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <future>
#include <numeric>

#include "cast_shadows.h"
#include "compact_basis.h"
#include "fit_plan.h"
#include "height_grid.h"
#include "hsh_fit.h"
#include "model_choice.h"
#include "parallel.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/horizon.h"
#include "screenlit/light_field.h"
#include "screenlit/rexr.h"
#include "screenlit/sampled_region.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

using RowMatrixF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// ---- 1. the request and the photos ------------------------------------------------------------

// One row band of every photo: samples[light][pixel·3 + c], black frame subtracted, ÷ intensity.
struct SampleBuf {
    std::vector<float> samples, black_rows;
};

// Checks what can be checked before a photo is opened; returns the photos' paths.
std::vector<std::string> CheckFitRequest(const LightSet& set, const FitOptions& opt, const std::string& out) {
    const size_t N = set.lights.size();
    if (N < 4)
        throw Error(set.source + ": " + std::to_string(N) + " photos; an HSH fit needs at least 4 (order 1)");
    if (opt.layout != "compact" && opt.layout != "full")
        throw Error("--layout: expected compact or full, got '" + opt.layout + "'");
    if (opt.components < 0 || opt.components > kRexrMaxComponents)
        throw Error("--components: " + std::to_string(opt.components) + " is outside 1.." +
                    std::to_string(kRexrMaxComponents));
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    if (opt.order != 0) {
        if (opt.order < 1 || opt.order > kMaxHshOrder)
            throw Error("--order: " + std::to_string(opt.order) + " out of range [1, " + std::to_string(kMaxHshOrder) + "]");
        if (size_t(HshTerms(opt.order)) > N)
            throw Error(set.source + ": order " + std::to_string(opt.order) + " needs at least " +
                        std::to_string(HshTerms(opt.order)) + " photos; this capture has " + std::to_string(N) +
                        " (order " + std::to_string(BestFeasibleOrder(N)) + " fits)");
    }
    // Never overwrite an input.
    std::vector<std::string> inputs = files;
    inputs.push_back(set.source);
    if (!set.black_frame.empty())
        inputs.push_back(set.Resolve(set.black_frame));
    RefuseToOverwriteInput(out, inputs);
    if (!opt.force && std::filesystem::exists(out))
        throw Error(out + ": already exists (use --force to replace it)");
    return files;
}

// The photos of a fit, opened once, read in row bands.
struct FitInputs {
    const LightSet& set;
    size_t N;
    std::vector<Vec3> dirs;
    PhotoStack stack;
    std::unique_ptr<PhotoStack> black;
    int W = 0, H = 0, band_rows = 0;

    FitInputs(const LightSet& s, const FitOptions& opt, const std::vector<std::string>& files)
        : set(s), N(s.lights.size()), stack(files, opt.encoding, opt.decode.get()) {
        for (const LightSample& l : set.lights)
            dirs.push_back(l.direction);
        if (!set.black_frame.empty()) {
            // Decoded exactly as the shots are: the calibration's gains apply to both.
            black = std::make_unique<PhotoStack>(std::vector<std::string>{set.Resolve(set.black_frame)}, opt.encoding,
                                                 opt.decode.get());
            if (black->Width() != stack.Width() || black->Height() != stack.Height())
                throw Error(set.Resolve(set.black_frame) + ": black frame size differs from the photos'");
        }
        W = stack.Width();
        H = stack.Height();
        const int align = std::max(16, stack.RowAlignment());
        band_rows = int(std::max<size_t>(1, opt.band_bytes / (N * size_t(W) * 3 * sizeof(float))));
        band_rows = std::min(std::max(align, band_rows / align * align), H);
    }

    void ReadBand(SampleBuf& b, int y0, int rows) {
        const size_t cols = size_t(W) * rows * 3;
        b.samples.resize(N * cols);
        if (black) {
            b.black_rows.resize(cols);
            black->ReadRows(0, y0, rows, b.black_rows.data());
        }
        ParallelFor(0, int64_t(N), [&](int64_t i) {
            float* row = &b.samples[size_t(i) * cols];
            stack.ReadRows(size_t(i), y0, rows, row);
            const float inv = float(1.0 / set.lights[size_t(i)].intensity);
            for (size_t k = 0; k < cols; ++k)
                row[k] = (row[k] - (black ? b.black_rows[k] : 0.0f)) * inv;
        });
    }
};

// ---- 2. the pixels the choices look at ------------------------------------------------------------

struct ModelSample {
    PixelSamples choice;  ///< ≤ 2000 pixels: the (order, λ, μ) choice and the compact layout's K
    PixelSamples basis;   ///< ≤ kBasisPixels pixels: the compact layout's basis
    int gx = 0, gy = 0;   ///< the depth grid (near field)
    std::vector<float> grid;  ///< [light][(k·gx + j)·3 + c]
};

constexpr size_t kChoicePixels = 2000, kBasisPixels = 16384;

// Every choice looks at the same 64 rows spread from top to bottom (all rows of a smaller
// image), whatever the band layout: read from the first band when it holds the whole image,
// else read first (for JPEG a pass over each photo), so that the choices see the object and
// not only the top strip of the frame, and a fit in many bands equals a fit in one. On them:
// the choice pixels (a golden-ratio spread of columns), the basis pixels (evenly spaced
// columns, each row's offset by the same sequence) and the depth grid.
ModelSample ReadModelSample(FitInputs& in, bool depth, const SampleBuf& first) {
    const int W = in.W, H = in.H;
    const size_t N = in.N;
    ModelSample s;
    s.gy = std::min(H, 64);
    s.gx = std::min({W, 256, std::max(2, int(std::lround(double(s.gy) * W / H)))});
    const int gx = s.gx, gy = s.gy, nrows = gy;
    if (depth)
        s.grid.assign(N * size_t(gx) * gy * 3, 0.0f);
    auto grid_x = [&](int j) { return std::min(W - 1, int((j + 0.5) * W / gx)); };
    auto grid_y = [&](int k) { return std::min(H - 1, int((k + 0.5) * H / gy)); };
    auto take = [](PixelSamples& ps, size_t j, size_t i, const float* row, int x, int y) {
        for (int c = 0; c < 3; ++c)
            ps.values[(i * ps.n + j) * 3 + c] = row[size_t(x) * 3 + c];
        ps.x[j] = x;
        ps.y[j] = y;
    };
    s.choice.Resize(N, std::min(size_t(W) * H, kChoicePixels));
    auto column = [&](size_t j) {
        return int(std::fmod(double(j / nrows) * 0.6180339887 + 0.5 * (j % nrows) / nrows, 1.0) * W);
    };
    const size_t per_row = std::min<size_t>(size_t(W), kBasisPixels / size_t(nrows));
    s.basis.Resize(N, per_row * size_t(nrows));
    SampleBuf one;  // one row of every photo, read like a band
    for (int k = 0; k < nrows; ++k) {
        const int y = grid_y(k);
        const bool in_first = in.band_rows >= H;
        if (!in_first)
            in.ReadBand(one, y, 1);
        const double shift = std::fmod(k * 0.6180339887, 1.0);
        for (size_t i = 0; i < N; ++i) {
            const float* row = in_first ? &first.samples[(i * size_t(H) + size_t(y)) * size_t(W) * 3]
                                        : &one.samples[i * size_t(W) * 3];
            for (size_t j = size_t(k); j < s.choice.n; j += size_t(nrows))
                take(s.choice, j, i, row, column(j), y);
            for (size_t q = 0; q < per_row; ++q)
                take(s.basis, size_t(k) * per_row + q, i, row, std::min(W - 1, int((q + shift) * W / per_row)), y);
            if (depth)
                for (int j = 0; j < gx; ++j)
                    for (int c = 0; c < 3; ++c)
                        s.grid[(i * size_t(gx) * gy + size_t(k) * gx + j) * 3 + c] = row[size_t(grid_x(j)) * 3 + c];
        }
    }
    return s;
}

// ---- 4. one projection per light-field node ---------------------------------------------------

// With node lights v_i = k_i·d_i the model is I_i = k_i·HSH(d_i): the node's projection is
// P(d)·diag(1/k) and its forward matrix diag(k)·A(d). Pixels blend the four nearest nodes
// bilinearly (the matrices are linear in the blend). The compact layout's encoder is folded in:
// F_c = D_c·P (K×N per channel) gives the planes straight from the samples.
struct NodeProjections {
    std::vector<Eigen::MatrixXf> P, A, QG;  ///< T×N, N×T, T×3 (prior gain times the Lambert lobe)
    std::vector<std::array<Eigen::MatrixXf, 3>> F, FQG;  ///< compact: K×N and K×3 per channel
};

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

// The blend of the four nodes around one point.
struct BlendedProjection {
    Eigen::MatrixXf P, A, QG;
    std::array<Eigen::MatrixXf, 3> F, FQG;
    void Blend(const NodeProjections& np, const LightField& field, double x, double y, bool full, bool compact) {
        int idx[4];
        double wt[4];
        field.Weights(x, y, idx, wt);
        auto mix = [&](Eigen::MatrixXf& out, auto&& get) {
            out = get(size_t(idx[0])) * float(wt[0]);
            for (int q = 1; q < 4; ++q)
                if (wt[q] != 0.0)
                    out += get(size_t(idx[q])) * float(wt[q]);
        };
        mix(QG, [&](size_t i) -> const Eigen::MatrixXf& { return np.QG[i]; });
        if (full) {
            mix(P, [&](size_t i) -> const Eigen::MatrixXf& { return np.P[i]; });
            mix(A, [&](size_t i) -> const Eigen::MatrixXf& { return np.A[i]; });
        }
        if (compact)
            for (int c = 0; c < 3; ++c) {
                mix(F[c], [&](size_t i) -> const Eigen::MatrixXf& { return np.F[i][c]; });
                mix(FQG[c], [&](size_t i) -> const Eigen::MatrixXf& { return np.FQG[i][c]; });
            }
    }
};

// ---- 5. the compact layout ----------------------------------------------------------------------

struct CompactChoice {
    CompactEncoder encoder;
    double noise_sigma = 0.0;   ///< photo noise per sample, 0–255
    double signal_tail = 0.0;   ///< the signal left out beyond K, 0–255
    double quant_error = 0.0;   ///< 0–255
};

// The basis pixels fitted exactly as the band fit will fit them (near field, the chosen model),
// their colour factored out; the PCA in the relit metric; K from the signal it would leave out
// above the photo noise (σ² from the fits' residuals: their lower quartile, where the model
// fits and what is left is noise); the steps from the model's leave-one-out error.
CompactChoice BuildCompactLayout(const RexrHeader& hdr, const ModelSample& s, const ModelChoice& choice,
                                 const NodeProjections& np, const LightField& field, size_t N, int components) {
    const int T = HshTerms(choice.order), Dm = 3 * T;
    const size_t n = s.basis.n;
    const float eps = CompactModel().chroma_epsilon;
    std::vector<float> z(n * size_t(Dm));
    std::vector<double> residual(n, 0.0);  // per pixel: mean square over its samples
    const int64_t chunks = int64_t((n + 255) / 256);
    ParallelFor(0, chunks, [&](int64_t ch) {
        BlendedProjection bp;
        PsWorkspace ws;
        std::vector<Vec3> lights;
        Eigen::MatrixXf I(Eigen::Index(N), 3);
        std::vector<float> rgb(N * 3);
        for (size_t j = size_t(ch) * 256; j < std::min(n, size_t(ch + 1) * 256); ++j) {
            const double x = s.basis.x[j] + 0.5, y = s.basis.y[j] + 0.5;
            bp.Blend(np, field, x, y, true, false);
            field.VectorsAt(x, y, lights);
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    I(Eigen::Index(i), c) = rgb[i * 3 + c] = s.basis.Pixel(i, j)[c];
            const LambertPixel lp = PhotometricStereo(lights, rgb.data(), ws);
            Eigen::MatrixXf C = bp.P * I;  // T×3
            if (choice.mu > 0.0) {
                const Eigen::VectorXf g = bp.QG * Eigen::Vector3f(float(lp.normal.x), float(lp.normal.y), float(lp.normal.z));
                for (int c = 0; c < 3; ++c)
                    C.col(c) += g * lp.albedo[c];
            }
            residual[j] = double((bp.A * C - I).squaredNorm()) / double(N * 3);
            float chi[3];
            ChromaFactors(lp.albedo[0], lp.albedo[1], lp.albedo[2], eps, chi);
            for (int t = 0; t < T; ++t)
                for (int c = 0; c < 3; ++c)
                    z[j * Dm + size_t(t) * 3 + c] = C(t, c) / chi[c];
        }
    });
    const CompactPca pca = ComputeCompactPca(RelitMetric(hdr), z, n, T);
    // Photo noise: a least-squares residual keeps (N − T)/N of it.
    std::nth_element(residual.begin(), residual.begin() + long(n / 4), residual.end());
    const double sigma2 = residual[n / 4] * double(N) / double(std::max<size_t>(1, N - size_t(T)));
    const size_t centre = size_t(field.NodesY() / 2) * size_t(field.NodesX()) + size_t(field.NodesX() / 2);
    const Eigen::VectorXd noise = ComponentNoise(pca, np.P[centre].cast<double>(), sigma2);
    const std::vector<double> tail = TruncationTail(pca, &noise);
    CompactChoice cc;
    const int K = components > 0 ? std::min(components, std::min(Dm, kRexrMaxComponents))
                                 : ChooseComponents(tail, choice.loocv * 255.0, std::min(Dm, kDefaultMaxComponents));
    cc.noise_sigma = 255.0 * std::sqrt(sigma2);
    cc.signal_tail = tail[size_t(K)];
    cc.quant_error = QuantizationError(choice.loocv * 255.0);
    cc.encoder = MakeCompactEncoder(pca, K, cc.quant_error, eps, z, n);
    return cc;
}

// ---- 6. the band pipeline -------------------------------------------------------------------------

// The band parts a fit writes: the model, normal, albedo, preview and confidence.
unsigned FitParts(bool compact) {
    return (compact ? kPartPlanes | kPartNormal | kPartAlbedo | kPartPreview : kPartAll) | kPartConfidence;
}

struct BandFitter {
    const RexrHeader& hdr;
    const LightField& field;
    const NodeProjections& np;
    const CompactEncoder* enc;  // null: the full layout
    size_t N;
    int W, T, span;
    double mu;
    std::vector<double> bdef;   // the HSH basis at the default light (the full layout's preview)
    ShadowCheckPlan check;      // where the cast shadows' check samples the photos
    double noise_floor = 0.0;   // the photos' noise floor: what the confidence compares albedos with

    // Fits rows [y0, y0 + rows) of `samples` (a band of every photo) into `band`; each row's
    // squared residuals into sq[0..rows) (summed later in row order, so that the statistics do
    // not depend on the bands, the threads or the tiles); the check's samples of those rows into
    // `shadow`, row by row.
    void Fit(const std::vector<float>& samples, int y0, int rows, RexrBand& band, RowSq* sq,
             std::vector<ShadowSample>& shadow) const {
        const bool compact = enc != nullptr;
        const int K = compact ? enc->model.components : 0;
        band.Resize(y0, rows, W, T, K, FitParts(compact));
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
        ParallelFor(0, rows, [&](int64_t r) {
            // Per-thread workspaces, kept across rows and bands: fresh multi-megabyte buffers per
            // row cost an mmap, page faults and zeroing each time.
            static thread_local std::vector<Vec3> lights;
            static thread_local PsWorkspace ws;
            static thread_local std::vector<float> blk;  // the span's samples, pixel-major: [x][light][channel]
            static thread_local BlendedProjection bp;
            static thread_local Eigen::MatrixXf C, R, G[3], Pl, Zh, Ch;
            static thread_local std::vector<float> chis;
            double l_fit = 0.0, l_full = 0.0, l_added = 0.0;
            const bool measure = (y0 + r) % 4 == 0;  // the fit RMSE is measured on every 4th row
            for (int xs = 0; xs < W; xs += span) {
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
                for (int xx = 0; xx < sw; ++xx) {
                    const size_t p = size_t(r) * W + xs + xx;
                    const LambertPixel lp = PhotometricStereo(lights, &blk[size_t(xx) * N * 3], ws);
                    const Eigen::Vector3f n(float(lp.normal.x), float(lp.normal.y), float(lp.normal.z));
                    for (int a = 0; a < 3; ++a)  // as the file holds it (FinishCompactBand is told so)
                        band.normal[size_t(a) * px + p] = compact ? QuantizeToStep(n(a), enc->model.normal_step) : n(a);
                    // The confidence as the file holds it: steps of 1/32 (0.19 bytes a pixel at 12 MP
                    // against 0.47 for 1/256; a weight needs no finer).
                    const double rho_y = (double(lp.albedo[0]) + lp.albedo[1] + lp.albedo[2]) / 3.0;
                    band.confidence[p] = std::round(NormalConfidence(lp.sigma_deg, rho_y, noise_floor) * 32.0f) / 32.0f;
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
                    for (int k = 0; k < K; ++k) {
                        double v = -enc->offset(k);
                        for (int c = 0; c < 3; ++c) {
                            double g = G[c](k, xx);
                            if (mu > 0.0)
                                g += double(bp.FQG[c].row(k).dot(n)) * lp.albedo[c];
                            v += g / chi[c];
                        }
                        const float q = QuantizeToStep(float(v), cm.step);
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
                    continue;
                R.noalias() = bp.A * C;
                R -= M.middleCols(c0, nc);
                l_full += R.squaredNorm();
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
                    R.noalias() = bp.A * (Ch - C);
                    l_added += R.squaredNorm();
                    R.noalias() = bp.A * Ch;
                    R -= M.middleCols(c0, nc);
                    l_fit += R.squaredNorm();
                }
            }
            if (!compact)
                l_fit = l_full;
            sq[r] = RowSq{l_fit, l_full, l_added};
        });
        if (compact)
            FinishCompactBand(hdr, band, true);  // every value quantised above: the preview from them
    }
};

// A three-stage pipeline over rows [ya, yb): while band k is fitted, band k+1 is read and
// decoded and band k-1 is handed to `sink` (converted and compressed into the file, or into a
// tile part) — two sample buffers, two output bands. bufs[0] holds the band at ya. Each row's
// squared residuals go to sq[y − ya].
using BandSink = std::function<void(const RexrBand& band, const RowSq* sq, const std::vector<ShadowSample>& shadow)>;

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
                        {&src.albedo, &dst.albedo}, {&src.preview, &dst.preview}, {&src.confidence, &dst.confidence}}) {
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
    const double measured = double(photos) * W * double((H + 3) / 4) * 3;
    rep.rmse = 255.0 * std::sqrt(fit / measured);
    rep.full_rmse = 255.0 * std::sqrt(full / measured);
    rep.compact_rmse_added = 255.0 * std::sqrt(added / measured);
}

RexrHeader MakeHeader(const FitInputs& in, const ModelChoice& choice, const FitOptions& opt) {
    RexrHeader hdr;
    hdr.width = in.W;
    hdr.height = in.H;
    hdr.order = choice.order;
    hdr.light_directions = in.dirs;
    Vec3 mean;
    double cone = 0;
    for (const Vec3& d : in.dirs) {
        mean += d;
        cone = std::max(cone, ZenithDeg(d));
    }
    hdr.default_light = Normalize(mean);
    hdr.sampled_cone_deg = cone;
    hdr.sampled_hull = SphericalHull(in.dirs);
    hdr.blend_width_deg = opt.blend_width_deg;
    hdr.horizon_azimuths = opt.shadows ? kHorizonAzimuths : 0;
    hdr.has_confidence = true;
    hdr.shadow_softness_deg = kShadowSoftnessDeg;
    hdr.regularization = choice.lambda;
    hdr.lambert_prior = choice.mu;
    if (in.set.geometry && in.set.geometry->config.camera.field_width_mm > 0.0 &&
        in.set.geometry->config.camera.width_px == in.W)
        hdr.pixel_mm = in.set.geometry->config.camera.field_width_mm / in.W;
    hdr.float_coefficients = opt.float_coefficients;
    hdr.color_space = "lin_rec709";
    hdr.input_colorspace = in.stack.EncodingName(0);
    return hdr;
}

// Stages 2–5 on the open photos: every choice made once for the whole image, as a plan
// (fit_plan.h) that tile jobs can share. When one band holds the whole image it is read into
// `first` (the choices read their rows from it; the band fit then starts from it).
FitPlan MakePlan(FitInputs& in, const FitOptions& opt, SampleBuf& first) {
    const LightSet& set = in.set;
    const int W = in.W, H = in.H;
    const size_t N = in.N;
    if (in.band_rows >= H)
        in.ReadBand(first, 0, in.band_rows);
    FitPlan p;
    p.photos = N;
    p.band_rows = in.band_rows;
    p.encoding = in.stack.EncodingName(0);
    p.key = FitPlanKey(set, opt, W, H, p.encoding);

    // 2. The pixels the choices look at; order, λ and μ by leave-one-out cross-validation.
    const bool depth = set.geometry != nullptr && opt.depth;
    const ModelSample sample = ReadModelSample(in, depth, first);
    // The photos' noise floor, then the model chosen on the pixels that hold a signal above it (a
    // frame of dark cloth would otherwise choose the model that fits the cloth's noise best).
    p.noise_floor = NoiseFloor(in.dirs, sample.choice, 2);
    const ModelChoice choice = ChooseModel(in.dirs, SignalPixels(in.dirs, sample.choice, p.noise_floor, 200),
                                           opt.order, opt.lambda, opt.lambert_prior);
    p.lambda = choice.lambda;
    p.mu = choice.mu;
    p.loocv = choice.loocv;

    // 3. Near field: the light at each point of the object, on its estimated surface.
    std::vector<float> heights;
    if (depth) {
        const LightField plane(set, W, H);
        const double pixel_mm = set.geometry->config.camera.field_width_mm / W;
        for (double z : EstimateHeights(plane, sample.grid, N, sample.gx, sample.gy, W, H, pixel_mm))
            heights.push_back(float(z));
        p.depth_min_mm = *std::min_element(heights.begin(), heights.end());
        p.depth_max_mm = *std::max_element(heights.begin(), heights.end());
    }
    p.hdr = MakeHeader(in, choice, opt);
    if (!heights.empty()) {
        p.hdr.height_grid_w = sample.gx;
        p.hdr.height_grid_h = sample.gy;
        p.hdr.height_grid_mm = heights;
    }
    const RexrHeader& h = p.hdr;
    const LightField field(set, W, H, 17, 13,
                           HeightGridFunction(h.height_grid_mm, h.height_grid_w, h.height_grid_h, W, H));

    // 4–5. The projections of the light field's nodes; the compact layout's basis, K and steps.
    if (opt.layout == "compact") {
        const NodeProjections np = BuildNodeProjections(field, choice, N);
        const CompactChoice cc = BuildCompactLayout(p.hdr, sample, choice, np, field, N, opt.components);
        p.compact = true;
        p.hdr.layout = "compact";
        p.hdr.compact = cc.encoder.model;
        p.encoder = cc.encoder;
        p.noise_sigma = cc.noise_sigma;
        p.signal_tail = cc.signal_tail;
        p.quant_error = cc.quant_error;
    }
    return p;
}

// What the band fit needs beyond the plan: the light field on the plan's surface, one
// projection per node (one node in the far field), the fitter. Built the same way from a plan
// read back from disk as from the plan just made, so every tile fits as the whole image would.
struct BandEngine {
    LightField field;
    NodeProjections np;
    std::unique_ptr<BandFitter> fitter;

    BandEngine(const LightSet& set, const FitPlan& p)
        : field(set, p.hdr.width, p.hdr.height, 17, 13,
                HeightGridFunction(p.hdr.height_grid_mm, p.hdr.height_grid_w, p.hdr.height_grid_h, p.hdr.width,
                                   p.hdr.height)) {
        ModelChoice choice;
        choice.order = p.hdr.order;
        choice.lambda = p.lambda;
        choice.mu = p.mu;
        choice.loocv = p.loocv;
        np = BuildNodeProjections(field, choice, p.photos);
        if (p.compact)
            AddCompactEncoder(np, p.encoder);
        // Pixels share a node blend over spans of a row: in the near field at most 64 spans per
        // row (the light changes by well under 0.5° across a span on a 5 cm object at 30 cm); in
        // the far field 256 pixels, so that a span's samples stay in the L2 cache.
        const int W = p.hdr.width;
        fitter.reset(new BandFitter{p.hdr, field, np, p.compact ? &p.encoder : nullptr, p.photos, W,
                                    HshTerms(choice.order), field.NearField() ? std::max(1, (W + 63) / 64) : std::min(W, 256),
                                    choice.mu, {}, MakeShadowCheckPlan(p.hdr), p.noise_floor});
        fitter->bdef.resize(size_t(fitter->T));
        HshBasis(choice.order, p.hdr.default_light, fitter->bdef.data());
    }
};

void FillReport(const FitPlan& p, FitReport& rep) {
    rep.width = p.hdr.width;
    rep.height = p.hdr.height;
    rep.photos = p.photos;
    rep.encoding = p.encoding;
    rep.layout = p.compact ? "compact" : "full";
    rep.order = p.hdr.order;
    rep.lambda = p.lambda;
    rep.lambert_prior = p.mu;
    rep.loocv_rmse = p.loocv * 255.0;
    rep.depth_min_mm = p.depth_min_mm;
    rep.depth_max_mm = p.depth_max_mm;
    if (p.compact) {
        rep.components = p.hdr.compact.components;
        rep.compact_step = p.hdr.compact.step;
        rep.noise_sigma = p.noise_sigma;
        rep.signal_tail = p.signal_tail;
        rep.quant_error = p.quant_error;
    }
}

// The cast shadows of the bands gathered, handed to the writer, and said in the report.
void FinishShadows(CastShadowBuilder* shadows, RexrWriter& writer, FitReport& rep) {
    if (!shadows) {
        rep.cast_shadows = "none: not asked for (--no-shadows)";
        return;
    }
    CastShadows cs = shadows->Finish();
    rep.cast_shadows = cs.note;
    rep.shadows_stored = !cs.codes.empty();
    writer.SetCastShadows(std::move(cs.codes), cs.note);
}

void CheckPlanFits(const FitPlan& p, const FitInputs& in, const FitOptions& opt, const std::string& plan_path) {
    if (p.key != FitPlanKey(in.set, opt, in.W, in.H, in.stack.EncodingName(0)))
        throw Error(plan_path + ": made for another capture or other options than " + in.set.source +
                    " with these (remove the tiles' folder to start again)");
}

}  // namespace

FitReport FitCapture(const LightSet& set, const FitOptions& opt, const std::string& out, const ProgressFn& progress) {
    FitInputs in(set, opt, CheckFitRequest(set, opt, out));
    SampleBuf bufs[2];
    if (progress)
        progress(0, size_t(in.H));
    const FitPlan plan = MakePlan(in, opt, bufs[0]);
    if (in.band_rows < in.H)
        in.ReadBand(bufs[0], 0, in.band_rows);
    FitReport rep;
    FillReport(plan, rep);
    const BandEngine engine(set, plan);
    // 6. The bands, and the cast shadows from them.
    RexrWriter writer(out, plan.hdr, opt.force);
    std::unique_ptr<CastShadowBuilder> shadows;
    if (plan.hdr.horizon_azimuths > 0)
        shadows = std::make_unique<CastShadowBuilder>(plan.hdr);
    std::vector<RowSq> sq;
    FitBands(in, *engine.fitter, bufs, 0, in.H, sq,
             [&writer, &shadows](const RexrBand& b, const RowSq*, const std::vector<ShadowSample>& s) {
                 writer.WriteBand(b);
                 if (shadows)
                     shadows->AddBand(b, s);
             },
             progress);
    AddRowStats(sq, in.N, in.W, in.H, rep);
    FinishShadows(shadows.get(), writer, rep);
    writer.SetFitRmse(rep.rmse);
    writer.SetCompactRmse(rep.compact_rmse_added);
    writer.Finish();
    return rep;
}

namespace {

bool PlanCurrent(const FitInputs& in, const FitOptions& opt, const std::string& plan_path) {
    std::error_code ec;
    if (!std::filesystem::exists(plan_path, ec))
        return false;
    try {
        return ReadFitPlan(plan_path).key == FitPlanKey(in.set, opt, in.W, in.H, in.stack.EncodingName(0));
    } catch (const Error&) {
        return false;
    }
}

bool PartDone(const std::string& part, uint64_t id, const RexrHeader& hdr, int y0, int y1) {
    std::error_code ec;
    if (!std::filesystem::exists(part, ec))
        return false;
    try {
        const TilePartReader done(part, id, hdr);
        return done.Y0() == y0 && done.Y1() == y1;
    } catch (const Error&) {
        return false;
    }
}

std::vector<std::string> PhotoFiles(const LightSet& set) {
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    return files;
}

}  // namespace

bool FitPlanCurrent(const LightSet& set, const FitOptions& opt, const std::string& plan) {
    const FitInputs in(set, opt, PhotoFiles(set));
    return PlanCurrent(in, opt, plan);
}

int FitPlanHeight(const std::string& plan) { return ReadFitPlan(plan).hdr.height; }

bool TilePartDone(const std::string& part, const std::string& plan_path, int tile, int tiles) {
    try {
        const FitPlan plan = ReadFitPlan(plan_path);
        const auto ranges = TileRows(plan.hdr.height, tiles);
        if (tile < 0 || size_t(tile) >= ranges.size())
            return false;
        return PartDone(part, FitPlanId(plan_path), plan.hdr, ranges[size_t(tile)].first, ranges[size_t(tile)].second);
    } catch (const Error&) {
        return false;
    }
}

int FitPlanStage(const LightSet& set, const FitOptions& opt, const std::string& out, const std::string& plan_path) {
    FitInputs in(set, opt, CheckFitRequest(set, opt, out));
    if (PlanCurrent(in, opt, plan_path))  // a rerun: keep the plan its parts were made with
        return in.H;
    SampleBuf first;
    WriteFitPlan(MakePlan(in, opt, first), plan_path);
    return in.H;
}

bool FitTileStage(const LightSet& set, const FitOptions& opt, const std::string& plan_path, int tile, int tiles,
                  const std::string& part, const ProgressFn& progress) {
    const std::vector<std::string> files = PhotoFiles(set);
    FitInputs in(set, opt, files);
    const FitPlan plan = ReadFitPlan(plan_path);
    CheckPlanFits(plan, in, opt, plan_path);
    const std::vector<std::pair<int, int>> ranges = TileRows(in.H, tiles);
    if (tile < 0 || size_t(tile) >= ranges.size())
        throw Error(part + ": tile " + std::to_string(tile) + " of " + std::to_string(ranges.size()) +
                    " (the image has " + std::to_string(in.H) + " rows)");
    const int y0 = ranges[size_t(tile)].first, y1 = ranges[size_t(tile)].second;
    RefuseToOverwriteInput(part, files);
    const uint64_t id = FitPlanId(plan_path);
    if (PartDone(part, id, plan.hdr, y0, y1))
        return false;
    const BandEngine engine(set, plan);
    SampleBuf bufs[2];
    in.ReadBand(bufs[0], y0, std::min(in.band_rows, y1 - y0));
    TilePartWriter writer(part, id, plan.hdr, y0, y1);
    std::vector<RowSq> sq;
    FitBands(in, *engine.fitter, bufs, y0, y1, sq,
             [&writer](const RexrBand& b, const RowSq* r, const std::vector<ShadowSample>& s) { writer.Write(b, r, s); },
             progress);
    writer.Finish();
    return true;
}

FitReport FitAssembleStage(const std::string& plan_path, const std::vector<std::string>& parts, const std::string& out,
                           bool force, const ProgressFn& progress) {
    const FitPlan plan = ReadFitPlan(plan_path);
    const uint64_t id = FitPlanId(plan_path);
    FitReport rep;
    FillReport(plan, rep);
    const int H = plan.hdr.height;
    // The parts, in row order, must cover the image exactly once; each is checked before a pixel is written.
    std::vector<std::unique_ptr<TilePartReader>> readers;
    for (const std::string& p : parts)
        readers.push_back(std::make_unique<TilePartReader>(p, id, plan.hdr));
    std::sort(readers.begin(), readers.end(), [](const auto& a, const auto& b) { return a->Y0() < b->Y0(); });
    int next = 0;
    for (size_t i = 0; i < readers.size(); ++i) {
        if (readers[i]->Y0() != next)
            throw Error(out + ": the tile parts do not cover rows " + std::to_string(next) + ".." +
                        std::to_string(readers[i]->Y0()) + " (a tile is missing or two overlap)");
        next = readers[i]->Y1();
    }
    if (next != H)
        throw Error(out + ": the tile parts end at row " + std::to_string(next) + " of " + std::to_string(H));
    // The parts' bands regrouped into the single fit's bands (plan.band_rows from row 0).
    RexrWriter writer(out, plan.hdr, force);
    std::unique_ptr<CastShadowBuilder> shadows;
    if (plan.hdr.horizon_azimuths > 0)
        shadows = std::make_unique<CastShadowBuilder>(plan.hdr);
    const ShadowCheckPlan check = MakeShadowCheckPlan(plan.hdr);
    const size_t per_check_row = size_t(check.PerRow(plan.hdr.width)) * check.lights.size();
    std::vector<RowSq> sq, band_sq;
    std::vector<ShadowSample> samples, band_samples, out_samples;  // the check's, in row order
    size_t taken_samples = 0;
    RexrBand in_band, out_band;
    const bool compact = plan.compact;
    const unsigned parts_mask = FitParts(compact);
    const int K = compact ? plan.hdr.compact.components : 0, T = plan.hdr.Terms(), W = plan.hdr.width;
    int filled = 0;
    auto start_band = [&](int y0) {
        out_band.Resize(y0, std::min(plan.band_rows, H - y0), W, T, K, parts_mask);
        filled = 0;
    };
    start_band(0);
    for (auto& r : readers)
        while (r->Next(in_band, band_sq, band_samples)) {
            sq.insert(sq.end(), band_sq.begin(), band_sq.end());
            samples.insert(samples.end(), band_samples.begin(), band_samples.end());
            for (int taken = 0; taken < in_band.rows;) {
                const int n = std::min(in_band.rows - taken, out_band.rows - filled);
                CopyRows(in_band, taken, out_band, filled, n);
                taken += n;
                filled += n;
                if (filled == out_band.rows) {
                    writer.WriteBand(out_band);
                    if (shadows) {
                        size_t rows_checked = 0;
                        for (int y = out_band.y0; y < out_band.y0 + out_band.rows; ++y)
                            rows_checked += check.Row(y) ? 1 : 0;
                        const size_t count = rows_checked * per_check_row;
                        out_samples.assign(samples.begin() + ptrdiff_t(taken_samples),
                                           samples.begin() + ptrdiff_t(taken_samples + count));
                        taken_samples += count;
                        shadows->AddBand(out_band, out_samples);
                    }
                    if (progress)
                        progress(size_t(out_band.y0 + out_band.rows), size_t(H));
                    if (out_band.y0 + out_band.rows < H)
                        start_band(out_band.y0 + out_band.rows);
                }
            }
        }
    AddRowStats(sq, plan.photos, plan.hdr.width, H, rep);
    FinishShadows(shadows.get(), writer, rep);
    writer.SetFitRmse(rep.rmse);
    writer.SetCompactRmse(rep.compact_rmse_added);
    writer.Finish();
    return rep;
}

std::vector<std::pair<int, int>> TileRows(int height, int tiles) {
    if (tiles < 1)
        throw Error("--tiles: expected at least 1, got " + std::to_string(tiles));
    // Boundaries on multiples of 16 rows (a JPEG's MCU rows decode once), as even as that allows.
    const int units = (height + 15) / 16;
    const int n = std::min(tiles, units);
    std::vector<std::pair<int, int>> r;
    for (int i = 0; i < n; ++i) {
        const int a = std::min(height, int(int64_t(units) * i / n) * 16);
        const int b = i + 1 == n ? height : std::min(height, int(int64_t(units) * (i + 1) / n) * 16);
        r.emplace_back(a, b);
    }
    return r;
}

}  // namespace screenlit
