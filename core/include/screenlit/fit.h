// SPDX-License-Identifier: MIT
// screenlit — fitting a capture: per-pixel HSH coefficients (regularised least squares,
// one shared projection matrix) and Lambertian photometric stereo (normal, albedo, with
// shadow/highlight rejection), streamed in row bands into a .rexr.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"
#include "screenlit/progress.h"

namespace screenlit {

struct FitOptions {
    int order = 0;              ///< HSH order 1–5; 0 = auto (leave-one-out CV)
    double lambda = -1.0;       ///< ridge weight on high orders; < 0 = auto
    /// Weight μ of the pull of every coefficient towards the pixel's Lambertian lobe
    /// (ρ·G·n): it steers what the sampled lights do not constrain — the extrapolation
    /// beyond the sampled cone — towards Lambert. 0 = off (plain regularised HSH);
    /// < 0 = auto: chosen with order and λ by leave-one-out error.
    double lambert_prior = -1.0;
    InputEncoding encoding = InputEncoding::Auto;
    std::shared_ptr<const PixelDecode> decode;  ///< an OCIO input colour space (overrides `encoding`)
    bool float_coefficients = false;
    double blend_width_deg = 15.0;
    bool force = false;
    size_t band_bytes = size_t(64) << 20;   ///< photo samples held at once
    /// Near field: estimate the object's height from a first photometric stereo on a coarse
    /// grid and evaluate the light field on that surface instead of the plane z = 0.
    bool depth = true;
};

struct FitReport {
    int width = 0, height = 0, order = 0;
    size_t photos = 0;
    double lambda = 0.0, lambert_prior = 0.0, rmse = 0.0, loocv_rmse = 0.0;
    double depth_min_mm = 0.0, depth_max_mm = 0.0;  ///< estimated height range (near field with depth)
    std::string encoding;
};

/// The T×N projection P = (AᵀA + λ·s·R)⁻¹Aᵀ (row-major) for lights `dirs`, where A is
/// the N×T HSH basis matrix, R = diag((l(l+1))²)/(n(n+1))² penalises high orders and
/// s = tr(AᵀA)/T makes λ scale-free. Plain least squares for λ = 0.
std::vector<double> HshProjection(const std::vector<Vec3>& dirs, int order, double lambda);

/// Leave-one-out RMSE (same units as `samples`) of an HSH fit of (order, λ, μ), over the
/// columns of `samples` (N rows, `cols` columns, row-major), in closed form. With
/// `prior` (T rows × `cols`, row-major) the penalty pulls towards those coefficients.
double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                    double mu = 0.0, const float* prior = nullptr);

struct LambertPixel {
    Vec3 normal{0, 0, 1};
    float albedo[3] = {0, 0, 0};
    bool ok = false;
};

/// Woodham photometric stereo for one pixel: least squares I = ρ n·l on the luminance.
/// A plain fit on all samples is kept when every sample faces the light and no residual
/// exceeds 3.5× the RMS residual (noise-like). Otherwise the fit restarts from rank trimming (the darkest 20 % and brightest 10 % dropped when N ≥ 10),
/// then re-selected up to 4 times from all samples: attached shadows (n·l̂ ≤ 0.05) and
/// samples whose residual exceeds 3 sigmas (σ = 1.2533·mean |residual| of the inliers) — the
/// highlights and cast shadows — are left out. Per-channel albedo
/// ρ_c = Σ I_c (n·l) / Σ (n·l)² over the inliers. A coloured pixel whose luminance fit leaves
/// more than 3 % relative RMS is refitted on the specular-free S = Σ_c I_c − 3·min_c I_c (white
/// highlights cancel); when that explains the samples five times better its normal is kept
/// and ρ_c is the mean of I_c/(n·l) over S's inliers ranked 5–25 % by Y/(n·l).
/// `lights` are light vectors (direction × relative intensity), `rgb` is N×3.
LambertPixel PhotometricStereo(const std::vector<Vec3>& lights, const float* rgb);

/// The whole fit, streamed into `out` (.rexr). Throws Error on bad input.
FitReport FitCapture(const LightSet& set, const FitOptions& opt, const std::string& out,
                     const ProgressFn& progress = nullptr);

}  // namespace screenlit
