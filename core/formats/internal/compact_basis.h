// SPDX-License-Identifier: MIT
// screenlit (private) — building the compact layout's basis for one image (docs/format.md,
// "The compact layout"): the relit metric, a principal-component analysis of the pixels'
// coefficient vectors with their colour factored out, the number of components from the signal
// they would leave out, the quantisation steps from the model's own error, and the encoder the
// band fit applies per pixel.
#pragma once

#include <Eigen/Dense>

#include <vector>

#include "screenlit/rexr.h"

namespace screenlit {

/// M (T×T): the mean of H(l)·H(l)ᵀ, H the model's basis (HSH, or the PTM biquadratic), over
/// the lights the model serves — half over the sampled lights, half over 2000 directions
/// spread over the hemisphere weighted by (1 − α(l))² (the sampled region and the blend band
/// around it). cᵀMc is then the relit mean square of a
/// coefficient vector c.
Eigen::MatrixXd RelitMetric(const RexrHeader& h);

/// The principal components of vectors z (3T values each, index t·3 + c) in the metric M
/// applied per channel: y = (S ⊗ I₃)·z with S = M^½, so that a distance in y is a relit RMS.
struct CompactPca {
    int terms = 0;
    Eigen::MatrixXd S, S_inv;      ///< T×T
    Eigen::VectorXd mean;          ///< 3T, of y
    Eigen::VectorXd variance;      ///< 3T eigenvalues, largest first
    Eigen::MatrixXd U;             ///< 3T×3T eigenvectors (columns), in the same order
};
CompactPca ComputeCompactPca(const Eigen::MatrixXd& M, const std::vector<float>& z, size_t n, int terms);

/// The part of each component's variance that is photo noise: σ² per sample through the
/// projection P (T×N) of the fit, noise_k = σ²·Σ_c u_kcᵀ·S·P·Pᵀ·S·u_kc (u_kc: the channel-c
/// entries of component k), for pixels of neutral colour (χ = 1).
Eigen::VectorXd ComponentNoise(const CompactPca& pca, const Eigen::MatrixXd& P, double sigma2);

/// The relit RMS (0–255, over the metric, per channel) of what is left out beyond the first K
/// components, K = 0..3T: the whole variance, or (with `noise`) only its part above the noise.
std::vector<double> TruncationTail(const CompactPca& pca, const Eigen::VectorXd* noise);

/// The per-pixel encoder of the fit and of convert: p = analysis·z − offset with z_{t,c} =
/// c_{t,c}/χ_c, and the model the header stores (mean and basis on the decoding side).
struct CompactEncoder {
    CompactModel model;
    Eigen::MatrixXf analysis;      ///< K × 3T
    Eigen::VectorXf offset;        ///< K
    Eigen::VectorXf zero;          ///< K: each plane's stored value at the mean (its shift)
    float tail_sq = 0.0f;          ///< TruncatePlanes: the sum of squares a pixel's tail may leave out
};
/// A pixel's own component count: its trailing planes set to their `zero` (the mean's value)
/// while together they hold at most enc.tail_sq (1.5·(error/255)²: a relit RMS of error/√2 per
/// channel, half the quantisation's variance, so that the two add at most √1.5 = 1.22 of the
/// quantisation's own; at `error` itself the matte sphere's held-out error rose 0.06 more, at
/// error/√2 0.006, simulated). Where the photos
/// carry no signal (dark cloth, background) the planes beyond the first few are then constant,
/// which PIZ stores in almost nothing; readers see ordinary planes. v: the K unquantised planes.
void TruncatePlanes(const CompactEncoder& enc, float* v);
/// `error` (0–255): the relit RMS the quantisation may add; it sets the planes' step
/// (q·√K/6 = error) and the albedo's (RMS error/2), each the nearest power of two; normals are
/// stored to 2⁻⁹ (every direction within 0.097°). Each plane is shifted by a multiple of its
/// step so that it is non-negative over the sample `z` (n vectors of 3T): PIZ's value table
/// orders half floats by bit pattern, negatives after every positive, which breaks its
/// wavelet's smoothness (a zero-mean plane took 2.3× the bytes); the shift is folded into the
/// stored mean, so decoding does not change. Sets `zero` and `tail_sq` (TruncatePlanes).
CompactEncoder MakeCompactEncoder(const CompactPca& pca, int components, double error, float chroma_epsilon,
                                  const std::vector<float>& z, size_t n);

/// Encodes a band holding every coefficient (band.coeff) and its albedo into the compact
/// layout's planes, as the fit does per pixel: the albedo quantised, χ from it, the planes
/// p = analysis·(c/χ) − offset quantised, then FinishCompactBand. Returns the sum over the
/// band's pixels and channels of the relit squared error the encoding adds, over the metric M.
double EncodeCompactBand(const CompactEncoder& enc, const RexrHeader& h, const Eigen::MatrixXd& M, RexrBand& band);

/// How the default compact layout chooses. K: the smallest whose signal tail (TruncationTail
/// above the noise) is at most min(kTruncationError, E/4) for the model's leave-one-out error
/// E, and at most kDefaultMaxComponents (each plane is one more channel to decode on every relit
/// open: 24 keep a 12 MP open within 2x of an ordinary RGB EXR's); leaving out signal moves the relit values where the
/// model is already wrong (shadow edges, highlights), so the held-out error grows by about
/// 0.06–0.2 × the tail (measured on the simulator's scenes), i.e. ≤ 0.1 and ≤ 5 % here. Quantisation: an error e with e² = 2·E·kQuantTolerance
/// for the model's leave-one-out error E (clamped to [kMinQuantError, kMaxQuantError]):
/// independent rounding noise e raises an error E by about e²/(2E), 0.05 at most.
constexpr double kTruncationError = 0.5;
constexpr double kQuantTolerance = 0.05;
constexpr double kMinQuantError = 0.05, kMaxQuantError = 1.0;
constexpr int kDefaultMaxComponents = 24;
int ChooseComponents(const std::vector<double>& signal_tail, double loocv_error, int k_max);
double QuantizationError(double loocv_error);

}  // namespace screenlit
