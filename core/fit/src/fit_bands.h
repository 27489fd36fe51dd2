// SPDX-License-Identifier: MIT
// screenlit (private to fit) — the band fit (stages 4 and 6 of fit.cpp): the photos read in
// row bands, one projection per light-field node, the per-pixel fit of a band into what the
// .rexr stores (with its confidence and the cast shadows' check samples), and the pipeline that
// reads, fits and hands on bands at once.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cast_shadows.h"
#include "compact_basis.h"
#include "fit_plan.h"
#include "model_choice.h"
#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/fit.h"
#include "screenlit/light_field.h"
#include "screenlit/photo_stack.h"
#include "screenlit/reflectance.h"
#include "screenlit/relightable.h"

namespace screenlit {
namespace fit_stages {

using RowMatrixF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// One row band of every photo: samples[light][pixel·3 + c], black frame subtracted, ÷ intensity.
struct SampleBuf {
    std::vector<float> samples, black_rows;
};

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

// ---- 2b. the reflectance layer -------------------------------------------------------------------

// Each photo's clip level in sample units (PhotoStack::ClipLevel ÷ its intensity); 3·10³⁸ for
// float photos (they do not clip).
std::vector<float> ClipLevels(const FitInputs& in);

// Subtracts the lobe (k_s, e) at normal n from one pixel's samples rgb (N×3): k_s,c·|l_i|·
// BlinnPhongLobe(n, l̂_i, e) for light vector l_i, what the HSH then does not model. A clipped
// sample (at or above clip[i]) says only "at least": it keeps at least the diffuse part ρ_c·max(0,
// n·l_i) (what the HSH should model there), not the negative its clipped value less the lobe would
// leave. What was subtracted also into `lobe` (N×3) when not null.
void SubtractLobe(const std::vector<Vec3>& lights, const float ks[3], float e, Vec3 n, const float diffuse[3],
                  const float* clip, float* rgb, float* lobe);

// The sample's lobes: the share of the pixels of `signal` (the choice pixels with a signal) on
// which FitGlossy keeps one, and the capture's typical lobe (`prior`: the medians of the exponent and
// specular albedo of those whose highlight is not clipped, of all when fewer than 20 are not; 0
// without lobes). When the
// share is at least kLobeShare, the lobes (fitted with that prior) are subtracted from every pixel
// of `choice` and `basis` (under the declared directions), so that the model choice and the compact
// basis see what the band fit's HSH will model.
constexpr double kLobeShare = 0.01;
double SampleLobes(const std::vector<Vec3>& dirs, const std::vector<float>& clip, double noise,
                   const PixelSamples& signal, PixelSamples& choice, PixelSamples& basis, LobePrior& prior);

// The pixels of a band with a lobe.
inline size_t CountLobes(const RexrBand& b) {
    size_t n = 0;
    if (b.reflectance.size() == 4 * b.Pixels())
        for (size_t p = 3 * b.Pixels(); p < b.reflectance.size(); ++p)
            n += b.reflectance[p] > 0.0f;
    return n;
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

NodeProjections BuildNodeProjections(const LightField& field, const ModelChoice& choice, size_t N);

void AddCompactEncoder(NodeProjections& np, const CompactEncoder& enc);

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

// ---- 6. the band pipeline -------------------------------------------------------------------------

// The band parts a fit writes: the model, normal, albedo, preview and confidence (and the lobes).
inline unsigned FitParts(bool compact, bool lobes) {
    return (compact ? kPartPlanes | kPartNormal | kPartAlbedo | kPartPreview : kPartAll) | kPartConfidence |
           (lobes ? kPartReflectance : 0u);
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
    std::vector<float> clip;    // with a reflectance layer (hdr.has_reflectance): each photo's clip level
    LobePrior lobe_prior;       // and the capture's typical lobe (SampleLobes)

    // Fits rows [y0, y0 + rows) of `samples` (a band of every photo) into `band`; each row's
    // squared residuals into sq[0..rows) (summed later in row order, so that the statistics do
    // not depend on the bands, the threads or the tiles); the check's samples of those rows into
    // `shadow`, row by row.
    void Fit(const std::vector<float>& samples, int y0, int rows, RexrBand& band, RowSq* sq,
             std::vector<ShadowSample>& shadow) const;
};

// A three-stage pipeline over rows [ya, yb): while band k is fitted, band k+1 is read and
// decoded and band k-1 is handed to `sink` (converted and compressed into the file, or into a
// tile part) — two sample buffers, two output bands. bufs[0] holds the band at ya. Each row's
// squared residuals go to sq[y − ya].
using BandSink = std::function<void(const RexrBand& band, const RowSq* sq, const std::vector<ShadowSample>& shadow)>;

void FitBands(FitInputs& in, const BandFitter& fitter, SampleBuf bufs[2], int ya, int yb, std::vector<RowSq>& sq,
              const BandSink& sink, const ProgressFn& progress);

// Copies rows [from, from + n) of `src` to rows [to, to + n) of `dst` (same width and parts),
// plane by plane (a band's vectors are planar: [plane][row][x]).
void CopyRows(const RexrBand& src, int from, RexrBand& dst, int to, int n);

// The fit statistics from every row's squared residuals, summed in row order.
void AddRowStats(const std::vector<RowSq>& sq, size_t photos, int W, int H, FitReport& rep);

}  // namespace fit_stages
}  // namespace screenlit
