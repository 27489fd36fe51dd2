// SPDX-License-Identifier: MIT
// screenlit — the reflectance layer: per pixel a diffuse albedo and a Blinn–Phong lobe (specular
// albedo per channel and exponent), fitted jointly with the normal where the photos show a
// highlight that the Lambertian model cannot explain (metals, varnish, glaze); docs/format.md,
// "The reflectance".
#pragma once

#include <cmath>
#include <cstddef>
#include <vector>

#include "screenlit/photometric_stereo.h"
#include "screenlit/vec3.h"

namespace screenlit {

/// The lobe's exponents: a fit keeps e within these, a reader takes anything else as no lobe.
constexpr double kLobeMinExponent = 2.0;
/// A fitted lobe's exponent is at least this: broader Blinn–Phong lobes fall off over a dome's
/// lights as Lambert's cosine does, so a fit could trade the diffuse part for one (a matte sphere's
/// small model errors fitted as a "lobe" that replaced its albedo). Broadening by the normal's
/// error may store less.
constexpr double kLobeMinFitExponent = 8.0;
constexpr double kLobeMaxExponent = 4096.0;
/// A lobe's specular albedo per channel is at most this: the normalised lobe then reflects at most
/// the light it receives (energy conservation), which is what keeps a lobe seen only in its tail from
/// growing without bound.
constexpr double kLobeMaxSpecular = 1.0;

/// The normalised Blinn–Phong lobe in the file's units of "relit under unit light": for a unit
/// normal n, a unit light direction d and the camera's view v = (0, 0, 1),
///   lobe(d) = (e + 8)/8 · max(0, n·h)^e · max(0, n·d),   h = (d + v)/|d + v|,
/// so that a pixel of specular albedo k_s relit under d adds k_s·lobe(d) (the simulator's glossy
/// term, π·f_s·(n·d) with f_s = k_s·(e + 8)/(8π)·(n·h)^e). 0 for e outside the lobe's range.
/// n is normalised here: a stored normal is a unit vector only to its lattice's precision (|n| − 1
/// up to 1.4·10⁻³ on the compact layout's 2⁻⁹, 4·10⁻⁴ in half), and (n·h)^e raises that to the e-th
/// power (+11 % at a highlight's peak for e = 76, 16× for e = 2000).
inline double BlinnPhongLobe(Vec3 n, Vec3 d, double e) {
    if (!(e >= kLobeMinExponent && e <= kLobeMaxExponent))
        return 0.0;
    const double nl = Length(n);
    if (!(nl > 1e-12))
        return 0.0;
    const double nd = Dot(n, d) / nl;
    if (nd <= 0.0)
        return 0.0;
    const Vec3 hv(d.x, d.y, d.z + 1.0);
    const double hl = Length(hv);
    if (!(hl > 1e-12))
        return 0.0;
    const double nh = Dot(n, hv) / (hl * nl);
    if (nh <= 0.0)
        return 0.0;
    return (e + 8.0) / 8.0 * std::exp(e * std::log(nh)) * nd;
}

/// A sample below this fraction of what the fitted diffuse + lobe model predicts for it (and 3
/// noise deviations below) is a cast shadow, left out of the lobe's fit: a shadow keeps little but
/// ambient light, flare and interreflection. Relative to the joint model, not to the pixel's bright
/// level: a metal's samples away from its lobe are dark and the model says so.
constexpr double kLobeShadowFraction = 0.5;

/// A lobe is kept where at least this many samples measure it (its part above 3 noise deviations
/// and a tenth of the diffuse part): one sample fixes neither its direction nor its width, and a
/// lobe placed between lights on one highlight predicts the other lights worse than HSH does.
constexpr int kLobeMinSamples = 2;

/// One pixel's reflectance as fitted: diffuse + lobe explained the samples (`fitted`: the normal and
/// diffuse albedo are the joint fit's), and the lobe is kept (`lobe`: kLobeMinSamples measure it);
/// neither: the Lambertian fit stands.
struct GlossyPixel {
    bool fitted = false;
    bool lobe = false;
    Vec3 normal{0, 0, 1};
    float diffuse[3] = {0, 0, 0};   ///< the Lambertian albedo beside the lobe
    float specular[3] = {0, 0, 0};  ///< k_s per channel
    float exponent = 0.0f;          ///< e as stored: the lobe's predictive width (0 without a lobe)
    float fit_exponent = 0.0f;      ///< e as fitted, before the normal's error widened it
    float sigma_deg = 90.0f;        ///< the normal's standard error (degrees), as LambertPixel's
    bool clipped_lobe = false;      ///< a clipped sample where the lobe outshines the diffuse part
    int lobe_samples = 0;           ///< samples that measure the lobe (above 3σ + a tenth of the diffuse part)
    double sse_lambert = 0.0, sse_lobe = 0.0;  ///< luminance square residuals of the two models
};

/// Scratch space of one thread (no allocation once grown).
struct GlossyWorkspace {
    std::vector<double> y, k, model, res, lg, d, s, jac, r0, scratch;
    std::vector<Vec3> lights, dir, half;  // the lights of k, dir, half (computed once per set)
    std::vector<unsigned char> use, clipped, clip_c;
    std::vector<double> keep_nd, keep_lg, keep_d, keep_s;  // the solution's state, kept while Lambert is compared
    std::vector<float> f0, f1;  // the exponentials' and logarithms' arguments and values (single precision)
};

/// Fits diffuse + lobe to one pixel whose Lambertian fit `lp` leaves a highlight (a sample at
/// least 25 % plus 5 noise deviations above it); everything else returns quickly with no lobe.
/// `lights` are light vectors (direction × relative intensity), `rgb` the N×3 samples, `clip` the
/// N sample values at which a photo clips (a clipped channel only says "at least this"; +inf for
/// float photos; null: none clips), `noise` the photos' noise floor (per sample). The model Y_i = a·max(0, n·l_i) +
/// b·|l_i|·lobe(l̂_i) on the luminance (the channels' mean): for each (n, e) a and b by
/// non-negative least squares; n and e from a grid of starts (the Lambertian normal, the half
/// vectors of the brightest samples; e = 8 … 2048 by two octaves), then Levenberg–Marquardt on
/// (n, log e); cast shadows (3 robust deviations below the model) left out. Kept when it explains
/// the samples at least twice as well as Lambert (square residuals) by more than 20 noise
/// variances; then each channel's diffuse and specular albedo by non-negative least squares.
/// `prior` (0: none) holds the capture's typical exponent and specular albedo (the median of the
/// sample's lobes whose highlight is not clipped): pseudo-residuals of kPriorSigmas noise
/// deviations per octave of e, and per k_s of deviation from the typical k_s, pull towards them —
/// what decides the lobes the samples cannot resolve (a clipped highlight is matched by any lobe
/// above the clip; a sharp one seen by one light by any exponent).
constexpr double kPriorSigmas = 3.0;
struct LobePrior {
    double exponent = 0.0, specular = 0.0;
};
/// `hint`: a neighbour's fit (the previous pixel of a row's span), whose lobe is tried first; where
/// it explains this pixel's samples well the grid of starts is skipped.
GlossyPixel FitGlossy(const std::vector<Vec3>& lights, const float* rgb, const float* clip, const LambertPixel& lp,
                      double noise, GlossyWorkspace& ws, const LobePrior& prior = {}, const GlossyPixel* hint = nullptr);

/// The lobe fit's residuals r_i = y_i − a·D_i − b·S_i at normal n and exponent e (D_i = |l_i|·max(0,
/// n·l̂_i), S_i = |l_i|·lobe_i(e); a, b solved as FitGlossy does: non-negative, b ≤ kLobeMaxSpecular,
/// b pulled towards b0 by the pseudo-residual √wb·(b − b0), a clipped sample costing nothing where
/// the model reaches it), and where `jac` is given their Jacobian ∂r/∂(u, v, ln e) (N×3, row-major)
/// with a, b re-solved at every point (variable projection), about n(u, v) = normalise(n + u·t1 +
/// v·t2) for unit t1, t2 orthogonal to n, and the b prior's row ∂(√wb·(b0 − b))/∂(u, v, ln e) into
/// `prior_row`. What FitGlossy's Levenberg–Marquardt steps use, exposed to be checked.
void LobeResiduals(const std::vector<Vec3>& lights, const std::vector<double>& y,
                   const std::vector<unsigned char>& clipped, Vec3 n, Vec3 t1, Vec3 t2, double e, double wb, double b0,
                   GlossyWorkspace& ws, double& a, double& b, std::vector<double>& r, std::vector<double>* jac = nullptr,
                   double prior_row[3] = nullptr);

/// What a reader does with a band's lobes (planar: specular R, G, B, exponent, `pixels` each): a
/// pixel whose exponent is outside the lobe's range or whose values are not finite has none (all
/// four 0), specular albedos are clamped to [0, kLobeMaxSpecular].
void SanitiseLobes(float* planes, size_t pixels);

/// The reflectance layer as a file stores it: k_s per channel in [0, kLobeMaxSpecular] rounded to `step` (a
/// power of two, 0: as is), the exponent to 1/8 octave within the lobe's range (0: no lobe, and
/// then k_s = 0), both then to the nearest half (the file's type): idempotent.
void QuantizeLobe(float specular[3], float& exponent, float step);

}  // namespace screenlit
