// SPDX-License-Identifier: MIT
// screenlit — converting among .rexr, .rti, .ptm and relight's web format. Coefficients
// are copied exactly where basis and encoding agree (HSH ↔ HSH, same colour encoding,
// same or higher order); otherwise the source is relit over a dense set of light
// directions and the target basis refitted by weighted least squares.
#pragma once

#include <string>

#include "screenlit/rti_formats.h"

namespace screenlit {

struct ConvertOptions {
    /// Encoding of the output values: "srgb" (display-encoded, as the RTI viewers expect),
    /// "linear" (scene-linear), or "" for the output format's default (.rti/.ptm/web:
    /// srgb; .rexr: the source's own).
    std::string encoding;
    int order = 0;  ///< output HSH order, 0 = the source's (capped by the format: .rti 3, web 2)
    bool force = false;
    std::string layout = "compact";  ///< of a .rexr output: compact (the default) or full
    PtmWriteOptions ptm;             ///< of a .ptm output: rgb (the default), lrgb or jpeg-lrgb
    bool deepzoom = false;           ///< of a web output: Deep Zoom pyramids beside the planes
};

struct ConvertReport {
    RelightableFormat from = RelightableFormat::Unknown, to = RelightableFormat::Unknown;
    bool exact = false;               ///< coefficients copied, no refit
    bool kept_basis = false;          ///< relight's rbf/bilinear basis kept in the .rexr (full layout)
    std::string in_encoding, out_encoding;
    int in_terms = 0, out_terms = 0;
    int width = 0, height = 0;
    double refit_rmse = 0.0;          ///< 0–255: target model vs the relit source over the fit directions
    double refit_rmse_inside = 0.0;   ///< the same over the directions inside the sampled region
    int refit_directions = 0, refit_inside_directions = 0;
    QuantReport quant;                ///< for .rti/.ptm/web
    std::string layout;               ///< of a .rexr output
    int components = 0;               ///< compact .rexr: K
    double compact_rmse_added = 0.0;  ///< compact .rexr: relit RMSE (0–255) the encoding adds, over the sampled region
};

/// Output format from the path: .rexr, .rti, .ptm, or a folder (no extension) for
/// relight's web format.
RelightableFormat OutputFormatFor(const std::string& path);

ConvertReport Convert(const std::string& in, const std::string& out, const ConvertOptions& opt);

}  // namespace screenlit
