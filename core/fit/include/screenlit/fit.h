// SPDX-License-Identifier: MIT
// screenlit — fitting a capture: per-pixel HSH coefficients (regularised least squares,
// one shared projection matrix) and Lambertian photometric stereo (normal, albedo, with
// shadow/highlight rejection), streamed in row bands into a .rexr (compact or full layout).
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"
#include "screenlit/photometric_stereo.h"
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
    /// Cast shadows on the Lambertian term beyond the sampled region: the file gets a horizon
    /// part from the normals integrated into a height (horizon.h, docs/format.md). Off: the
    /// paper's Lambertian term, without shadows.
    bool shadows = true;
    /// The reflectance layer (reflectance.h): where the photos show highlights no Lambertian model
    /// explains (on at least 1 % of the pixels with a signal), a Blinn–Phong lobe per pixel fitted
    /// with the normal, and the HSH fitted to what the lobes leave. Off: HSH models the highlights.
    bool reflectance = true;
    bool force = false;
    size_t band_bytes = size_t(64) << 20;   ///< photo samples held at once
    /// Near field: estimate the object's height from a first photometric stereo on a coarse
    /// grid and evaluate the light field on that surface instead of the plane z = 0.
    bool depth = true;
    /// "compact" (the default: a per-image basis of quantised planes, docs/format.md) or
    /// "full" (every coefficient, lossless: archival and research).
    std::string layout = "compact";
    /// Compact layout: K, the planes kept (1..64); 0 = chosen from the signal they would leave
    /// out (at most 24: compact_basis.h).
    int components = 0;
};

struct FitReport {
    int width = 0, height = 0, order = 0;
    size_t photos = 0;
    double lambda = 0.0, lambert_prior = 0.0, rmse = 0.0, loocv_rmse = 0.0;
    double depth_min_mm = 0.0, depth_max_mm = 0.0;  ///< estimated height range (near field with depth)
    std::string encoding;
    std::string layout;
    /// The file's model against its photos is `rmse`; the full model's (for a compact file,
    /// its coefficients before encoding) `full_rmse`; the relit RMS difference between the
    /// two at the sampled lights `compact_rmse_added` (all 0–255, on every 8th row).
    double full_rmse = 0.0, compact_rmse_added = 0.0;
    /// Compact layout: K, the planes' step; the photo noise estimated from the fit's residuals,
    /// the signal (above that noise) the K components leave out, and the quantisation error
    /// allowed for (0–255 relit RMS).
    int components = 0;
    double compact_step = 0.0, noise_sigma = 0.0, signal_tail = 0.0, quant_error = 0.0;
    /// What the fit decided about cast shadows and why (the file's screenlit:castShadows).
    std::string cast_shadows;
    bool shadows_stored = false;
    /// The reflectance layer: whether the file has one, on what share of the choice pixels with a
    /// signal the sample found a lobe (what decided it), and on what share of all pixels the fit kept one.
    bool reflectance = false;
    double lobe_share_sample = 0.0, lobe_share = 0.0;
};

/// The whole fit, streamed into `out` (.rexr). Throws Error on bad input.
FitReport FitCapture(const LightSet& set, const FitOptions& opt, const std::string& out,
                     const ProgressFn& progress = nullptr);

// A fit split into row ranges, for jobs on other machines (docs/cluster.md): the stages of
// FitCapture, with what passes between them written to files in a shared folder.
/// Stage 1: every choice made once for the whole image (order, λ, μ, the depth grid, the
/// sampled region, the compact layout's basis and steps), written to `plan` (JSON); checks the
/// request as FitCapture would for `out`. A plan already there for this capture and these
/// options is kept (its parts stay valid). Returns the image height.
int FitPlanStage(const LightSet& set, const FitOptions& opt, const std::string& out, const std::string& plan);
/// Stage 2: the rows of tile `tile` of `tiles` (TileRows) fitted with the plan into the tile part
/// `part` (written whole or not at all). The plan must have been made for this capture with
/// these options. Returns false when `part` already holds that tile of that plan (nothing done).
bool FitTileStage(const LightSet& set, const FitOptions& opt, const std::string& plan, int tile, int tiles,
                  const std::string& part, const ProgressFn& progress = nullptr);
/// Whether `plan` exists and was made for this capture with these options.
bool FitPlanCurrent(const LightSet& set, const FitOptions& opt, const std::string& plan);
/// The image height of a plan (its tiles' rows: TileRows). Throws Error.
int FitPlanHeight(const std::string& plan);
/// Whether `part` holds tile `tile` of `tiles` of that plan (parts appear whole: they are staged).
bool TilePartDone(const std::string& part, const std::string& plan, int tile, int tiles);
/// Reads a tile part whole against its plan, checking every value as the assembly does before it
/// writes a pixel; returns the rows [first, second) it holds. Throws Error naming the file.
std::pair<int, int> ReadTilePart(const std::string& part, const std::string& plan);
/// Stage 3: the .rexr from the parts (together covering every row once), equal in every header
/// value and pixel to FitCapture's of the same capture and options.
FitReport FitAssembleStage(const std::string& plan, const std::vector<std::string>& parts, const std::string& out,
                           bool force, const ProgressFn& progress = nullptr);
/// The row ranges [first, second) of `tiles` tiles over `height` rows: on multiples of 16 rows,
/// as even as that allows (fewer tiles than asked when the image has fewer 16-row units).
std::vector<std::pair<int, int>> TileRows(int height, int tiles);

}  // namespace screenlit
