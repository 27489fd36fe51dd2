// SPDX-License-Identifier: MIT
// screenlit — adaptive capture (the paper's §4.3): fit, measure the cross-validated error,
// and while it is above a threshold raise the HSH order and light new, smaller patches
// where the sampled light directions leave the largest gaps. The photos come from a
// capture source: the simulator, or a photographer working through a capture folder
// round by round (resumable; photos already taken are never touched).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "screenlit/capture_config.h"
#include "screenlit/photo_stack.h"
#include "screenlit/capture_plan.h"
#include "screenlit/progress.h"

namespace screenlit {

/// Where the photos of a round come from.
class CaptureSource {
public:
    virtual ~CaptureSource() = default;
    /// Makes sure the photos of `round` (a plan whose files are relative to `round_dir`)
    /// exist. Returns false, with `message` saying what the user must do, when they are
    /// not there yet; throws Error when what is there does not match the plan.
    virtual bool Acquire(const CapturePlan& round, const std::string& round_dir, std::string& message) = 0;
    /// "simulated glossy sphere" / "capture folder".
    virtual std::string Name() const = 0;
    /// The extension of the photos it delivers.
    virtual std::string PhotoExtension(const CaptureConfig& cfg) const = 0;
    /// Where the truth is known (the simulator): RMSE (0–255) of the fit's relit images
    /// against the truth under distant lights spread over the monitors; < 0 otherwise.
    virtual double TruthRmse(const CaptureConfig& cfg, const std::string& rexr) {
        (void)cfg;
        (void)rexr;
        return -1.0;
    }
};

/// Renders every requested photo with the simulator (linear EXR, or 8-bit sRGB PNG).
std::unique_ptr<CaptureSource> MakeSimulatedSource(const std::string& scene, const std::string& material,
                                                   double noise, uint64_t seed, bool png);
/// A real shoot: writes the round's patterns and manifest and waits for the photos.
std::unique_ptr<CaptureSource> MakeFolderSource();

struct AdaptOptions {
    double threshold = 4.0;     ///< stop when the cross-validated RMSE (0–255) is at or below this
    int max_order = 5;
    size_t max_samples = 120;
    double samples_per_term = 2.0;  ///< a round of order n brings the capture to this × (n+1)² photos
    int min_patch_px = 16;      ///< patches may not shrink below this (pixels, shorter side)
    std::shared_ptr<const PixelDecode> decode;  ///< the photos' decode (a calibration); null = built-in
    InputEncoding encoding = InputEncoding::Auto;
};

struct AdaptRound {
    int iteration = 0, order = 0;
    size_t samples = 0;          ///< photos in the capture after this round
    int patch_w = 0, patch_h = 0;
    double exposure = 1.0;       ///< camera exposure relative to round 1 (whole stops): smaller patches are dimmer
    double rmse = -1.0;          ///< leave-one-out RMSE of the round's fit; < 0 = not fitted yet
    double truth_rmse = -1.0;    ///< simulated source: against the distant-light truth (< 0 = unknown)
};

struct AdaptResult {
    enum class Status { Done, ThresholdNotReached, WaitingForPhotos } status = Status::Done;
    std::vector<AdaptRound> rounds;
    std::string message;         ///< why it stopped, or what to shoot next
    std::string rexr;            ///< the final relightable image (when fitted)
    int chosen = 0;              ///< the iteration whose fit was written there
};

/// Runs (or resumes) the loop in `dir`: state in DIR/adapt.json, round K in DIR/round_K/
/// (a complete capture folder: patterns/, images/, capture.json, lights.lp), the whole
/// capture so far in DIR/capture.json, DIR/adapt.csv (iteration,order,samples,rmse) and
/// DIR/adapt.png (and DIR/adapt_truth.csv where the source knows the truth). The fit
/// written to `out_rexr` is the last round's when it reached the threshold, else the round
/// of least error. At the maximum order the loop also stops when the error rose in two
/// rounds running (more, smaller patches no longer help). Errors: a threshold ≤ 0, a
/// folder started with another configuration, photos that do not match a round's plan, a
/// configuration whose monitors cannot hold the smaller patches.
AdaptResult RunAdapt(const CaptureConfig& cfg, CaptureSource& source, const AdaptOptions& opt, const std::string& dir,
                     const std::string& out_rexr, const ProgressFn& progress = nullptr);

/// The patches of the next round: `count` rectangles of w × h pixels (on any monitor of
/// `cfg`) whose light directions at the object point are, one after another, the farthest
/// from every direction already sampled (greedy farthest-point sampling over a grid of
/// candidate positions, half a patch apart). Error when fewer than `count` candidates are
/// at least 0.5° from the sampled directions.
std::vector<PatchSpec> NextPatches(const CaptureConfig& cfg, const std::vector<Vec3>& sampled, size_t count, int w,
                                   int h);

}  // namespace screenlit
