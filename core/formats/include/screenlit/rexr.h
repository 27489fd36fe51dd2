// SPDX-License-Identifier: MIT
// screenlit — the relightable EXR (.rexr): a valid OpenEXR file holding per-pixel HSH
// coefficients (in full, or as the compact layout's quantised planes), the Lambertian normal
// and albedo, and an RGB preview. The layout is specified in docs/format.md; the reader
// validates every header value before it allocates anything.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "screenlit/relightable.h"

namespace screenlit {

/// The newest version written: 3 for files with a reflectance part, 2 for the others; version 1
/// (one part, full) is still read.
constexpr int kRexrVersion = 3;
/// At most this many sampled light directions (screenlit:lightDirections) are read.
constexpr size_t kRexrMaxLights = 100000;

/// Streams a .rexr to disk band by band: a multi-part scanline EXR whose parts are the preview
/// (part 0, what a plain EXR viewer shows), the normal, the albedo and the coefficients, then
/// the optional height and overview (docs/format.md); the overview is accumulated from the
/// stored values as the bands arrive and written as its rows complete. Writes to a temporary name; Finish() renames it into place. Destroying an
/// unfinished writer removes it.
class RexrWriter {
public:
    RexrWriter(const std::string& path, const RexrHeader& header, bool force);
    ~RexrWriter();
    /// Bands must arrive in order, top to bottom, holding what the layout stores: coeff (full)
    /// or planes (compact; quantised with FinishCompactBand), normal, albedo and preview.
    void WriteBand(const RexrBand& band);
    /// Cast shadows, for a header with horizon_azimuths > 0: the horizon grid's codes
    /// (HorizonMap's, azimuth-major, on the grid of RexrHorizonLevel), or empty to store no
    /// horizon, and the note saying why (screenlit:castShadows). Given before the first band (a
    /// copy of a file) the part is written directly; given later (a fit, which knows its shadows
    /// only after the last band) Finish() writes the file again with it, copying the other
    /// parts' compressed chunks. Required before Finish() when the header asks for shadows.
    void SetCastShadows(std::vector<uint8_t> codes, const std::string& note);
    /// Values known only after the last band, patched into their (fixed size) float
    /// attributes when the file is finished: screenlit:fitRMSE and screenlit:compactRMSE.
    void SetFitRmse(double rmse);
    void SetCompactRmse(double rmse);
    /// Closes the file, patches the statistics and renames it into place.
    void Finish();

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

/// A copy of `src` into a new .rexr keeps its cast shadows: sets `dst`'s horizon azimuths and
/// note from src's and fills `codes` (empty when src stored none). Returns whether the writer is
/// to be given them (SetCastShadows(codes, dst.cast_shadows), before the first band): whenever
/// src has a horizon or a note saying why it has none.
bool CopyCastShadows(RelightableReader& src, RexrHeader& dst, std::vector<uint8_t>& codes);

/// Copies the .rexr `in` into `out` as it stores it (a compact file's planes, not their
/// expansion; the confidence, the height, the cast shadows, the statistics), with `edit`
/// applied to the header first and `band_edit` (when given) to each band of 64 rows before it is
/// written. The output is written under a temporary name and renamed at the end, so `out` may
/// be `in` (with `force`). What `shape --store` and the viewer's stored scale use.
void CopyRexr(const std::string& in, const std::string& out, const std::function<void(RexrHeader&)>& edit,
              const std::function<void(RexrBand&)>& band_edit, bool force);

/// Opens a .rexr (or any EXR with screenlit:* attributes) and reads bands; each part of the
/// file is read only when asked for.
class RexrReader final : public RelightableReader {
public:
    explicit RexrReader(const std::string& path);
    ~RexrReader() override;
    const RexrHeader& Header() const override;
    void ReadBand(int y0, int rows, RexrBand& band, unsigned parts = kPartAll) override;
    void ReadOverview(RexrBand& band, unsigned parts) override;
    std::vector<uint8_t> ReadHorizonCodes() override;

private:
    void Read(bool overview, int y0, int rows, RexrBand& band, unsigned parts);
    void ReadHorizon(int y0, int rows, RexrBand& band);
    struct Impl;
    std::unique_ptr<Impl> m;
};

/// Cheap check: does the file start with the EXR magic number?
bool IsExrFile(const std::string& path);

}  // namespace screenlit
