// SPDX-License-Identifier: MIT
// screenlit (private) — the files of a fit split into row ranges (docs/cluster.md): the plan
// (every choice made once for the whole image: order, λ, μ, the depth grid, the sampled region,
// the compact layout's basis and steps) and the tile parts (rows fitted with that plan, as
// the .rexr writer takes them, with each row's squared residuals for the fit statistics).
#pragma once

#include <Eigen/Dense>

#include <array>
#include <cstdint>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "cast_shadows.h"
#include "compact_basis.h"
#include "screenlit/fit.h"
#include "screenlit/reflectance.h"
#include "screenlit/rexr.h"
#include "screenlit/staged_output.h"

namespace screenlit {

/// The fit's own errors are measured on every kMeasureRows-th row of the image (1.5 M pixels of
/// a 12 MP capture: their sampling error is negligible; measuring cost the band fit 14 % at 4).
constexpr int kMeasureRows = 8;

/// Squared residuals of one row (every kMeasureRows-th row is measured; the others hold zeros).
struct RowSq {
    double fit = 0.0, full = 0.0, added = 0.0;
};

/// What the first stages of a fit decide for the whole image.
struct FitPlan {
    std::string key;          ///< the capture and options it was made for (FitPlanKey)
    RexrHeader hdr;           ///< the file's header, without the fit statistics
    double lambda = 0.0, mu = 0.0, loocv = 0.0;
    bool compact = false;
    CompactEncoder encoder;   ///< compact layout
    double noise_sigma = 0.0, signal_tail = 0.0, quant_error = 0.0;
    double noise_floor = 0.0;  ///< the photos' noise floor (NoiseFloor), what the confidence compares albedos with
    double depth_min_mm = 0.0, depth_max_mm = 0.0;
    std::string encoding;     ///< how the photos were decoded
    size_t photos = 0;
    /// The rows of the bands a single fit hands to the .rexr writer: the assembly hands over the
    /// same bands, so that the file's chunks come in the same order (the files are byte-equal).
    int band_rows = 0;
    /// The reflectance layer (hdr.has_reflectance): each photo's clip level in sample units (÷ its
    /// intensity), what the lobe fit takes a clipped sample at; the share of the sample's pixels with
    /// a signal that showed a lobe (what decided it).
    std::vector<float> clip;
    double lobe_share_sample = 0.0;
    LobePrior lobe_prior;     ///< the capture's typical lobe (SampleLobes)
};

/// A text that changes with everything a tile's pixels depend on: the lights (directions,
/// intensities, files, the capture geometry's source), the photos' size and decoding, the options.
std::string FitPlanKey(const LightSet& set, const FitOptions& opt, int width, int height, const std::string& encoding);

/// The plan as JSON (doubles and floats written so that they read back bit for bit), staged.
void WriteFitPlan(const FitPlan& plan, const std::string& path);
/// Reads a plan, range-checking every value before it sizes anything. Throws Error.
FitPlan ReadFitPlan(const std::string& path);
/// A short fingerprint of a plan file's bytes, stamped into its parts.
uint64_t FitPlanId(const std::string& path);

/// A tile part: rows [y0, y1) written band by band (staged: it appears whole or not at all).
class TilePartWriter {
public:
    TilePartWriter(const std::string& path, uint64_t plan_id, const RexrHeader& hdr, int y0, int y1);
    /// A band's rows (model, normal, albedo, preview, confidence), their residuals and their
    /// cast-shadow check samples (MakeShadowCheckPlan's, row by row).
    void Write(const RexrBand& band, const RowSq* rows, const std::vector<ShadowSample>& samples);
    void Finish();

private:
    std::string m_path;
    StagedFile m_staged;
    std::ofstream m_out;
    int m_next = 0, m_end = 0;
    bool m_compact = false, m_lobes = false;
    ShadowCheckPlan m_check;
};

/// Reads a part band by band, checking it against the plan (size, rows, stamp) before it
/// allocates; Next() returns false after the last band.
class TilePartReader {
public:
    TilePartReader(const std::string& path, uint64_t plan_id, const RexrHeader& hdr);
    int Y0() const { return m_y0; }
    int Y1() const { return m_y1; }
    bool Next(RexrBand& band, std::vector<RowSq>& rows, std::vector<ShadowSample>& samples);

private:
    std::string m_path;
    std::ifstream m_in;
    const RexrHeader& m_hdr;
    uint64_t m_size = 0, m_pos = 0;
    int m_y0 = 0, m_y1 = 0, m_next = 0;
    ShadowCheckPlan m_check;
};

}  // namespace screenlit
