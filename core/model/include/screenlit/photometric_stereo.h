// SPDX-License-Identifier: MIT
// screenlit — Lambertian photometric stereo for one pixel, robust to shadows and highlights,
// with a specular-free refit for shiny (dielectric) pixels.
#pragma once

#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

#include "screenlit/vec3.h"

namespace screenlit {

struct LambertPixel {
    Vec3 normal{0, 0, 1};
    float albedo[3] = {0, 0, 0};
    /// The normal's standard error (degrees): with g = ρn fitted to the K inliers' signal by least
    /// squares, s² = Σ r²/(K − 3) their residual variance and Q = M⁻¹ (M = Σ l lᵀ over them)
    /// restricted to the plane ⊥ n, σ = √(s²·tr Q)/ρ — photo noise, JPEG, anything the
    /// Lambertian model leaves unexplained, few or badly spread lights. 90 when fewer than 5
    /// inliers are left, the fit failed or the error is larger.
    float sigma_deg = 90.0f;
    bool ok = false;
};

/// The confidence in a normal (docs/format.md, "The confidence"): θ₀²/(θ₀² + σ² + σ_f²) with
/// σ its standard error (degrees), σ_f = (n₀/ρ)·180/π the tilt an offset of the capture's noise
/// floor n₀ (a black level, flare, a sensor's dark signal: systematic, so no number of photos
/// averages it away) gives a pixel of luminance albedo ρ, and θ₀ = kNormalErrorFloorDeg the
/// floor of every normal's error (the stored normal's quantisation, the model's own): the
/// inverse-variance weight, 1 for an exact normal, ½ at σ² + σ_f² = θ₀², 0.1 at 6°.
constexpr double kNormalErrorFloorDeg = 2.0;
inline float NormalConfidence(float sigma_deg, double rho, double noise_floor) {
    const double t = kNormalErrorFloorDeg;
    const double f = rho > 0.0 ? noise_floor / rho * (180.0 / 3.14159265358979323846) : 90.0;
    const double sf = std::min(90.0, f);
    return float(t * t / (t * t + double(sigma_deg) * sigma_deg + sf * sf));
}

/// A cast shadow leaves a sample little but ambient light, flare and interreflection: a sample
/// below this fraction of the pixel's bright level (its rank-90 % sample, scaled by the light's
/// intensity over the brightest light's) is one. Where the robust path's fit leaves such samples
/// facing its normal, and at least half the samples facing it are above that level (and 5 of the
/// rank-trimmed ones), the robust path runs again with them left out of its first fit, so that a
/// pixel in a groove, cast-shadowed under many of a dome's lights, is not fitted to its shadows.
/// Not where most are below: a metal's samples away from its lobe are as dark, and a fit to its few
/// bright ones is a lobe's, not a lit surface's. A second fit that is not lit under half the samples
/// facing its own normal, or faces away from the camera (n·v ≤ 0), is one of those too: the first
/// stands.
constexpr double kCastShadowLevel = 0.1;

/// Scratch space of one thread, so that the per-pixel solve allocates nothing; it also keeps
/// what depends on the lights alone while consecutive calls share them.
struct PsWorkspace {
    std::vector<Vec3> lights;
    std::vector<double> facing, outer;
    double gram_all[6] = {0, 0, 0, 0, 0, 0};
    std::vector<double> y, res, s;
    std::vector<std::pair<double, size_t>> q;
    std::vector<size_t> keep, next, keep_l, keep_first;
};

/// PhotometricStereo for `count` pixels at once, their samples pixel-major (pixel p's N×3 at
/// rgb + p·N·3), into out[0..count): the same fit in single precision, eight pixels a step (one
/// per vector lane; AVX2 where the processor has it; 3.9× on a dome capture of a rock on cloth,
/// 1.5× where many pixels shine), the fit's own per span; pixels whose coloured
/// highlights pass the specular-free refit's gate, and captures of fewer than 10 or more than 64
/// photos, take PhotometricStereo.
void PhotometricStereoBatch(const std::vector<Vec3>& lights, const float* rgb, size_t count, PsWorkspace& ws,
                            LambertPixel* out);

/// Woodham photometric stereo for one pixel: least squares I = ρ n·l on the luminance.
/// A plain fit on all samples is kept when every sample faces the light, no residual
/// exceeds 3.5× the RMS residual (noise-like) and none is below kCastShadowLevel of its prediction. Otherwise the fit restarts from rank trimming (the darkest 20 % and brightest 10 % dropped when N ≥ 10,
/// and, in a second fit, the cast shadows below kCastShadowLevel),
/// then re-selected up to 4 times from all samples: attached shadows (n·l̂ ≤ 0.05) and
/// samples whose residual exceeds 3 sigmas (σ = 1.2533·mean |residual| of the inliers) — the
/// highlights and cast shadows — are left out. Per-channel albedo
/// ρ_c = Σ I_c (n·l) / Σ (n·l)² over the inliers. A coloured pixel whose luminance fit leaves
/// more than 3 % relative RMS is refitted on the specular-free S = Σ_c I_c − 3·min_c I_c (white
/// highlights cancel) — when a plain fit of S on the luminance inliers already explains it at
/// least twice as well — and when that explains the samples five times better its normal is kept
/// and ρ_c is the mean of I_c/(n·l) over S's inliers ranked 5–25 % by Y/(n·l).
/// `lights` are light vectors (direction × relative intensity), `rgb` is N×3.
LambertPixel PhotometricStereo(const std::vector<Vec3>& lights, const float* rgb);
/// The same with a caller's workspace (no allocation once it has grown).
LambertPixel PhotometricStereo(const std::vector<Vec3>& lights, const float* rgb, PsWorkspace& ws);

}  // namespace screenlit
