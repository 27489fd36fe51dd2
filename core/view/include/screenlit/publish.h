// SPDX-License-Identifier: MIT
// screenlit — a relightable as a static web site's data (`screenlit publish`): the model as
// 8-bit PNG tiles per pyramid level, the light-dependent weights on a grid of light directions,
// and model.json describing both. The page (web/view.* with web/static.js) relights in the
// browser; docs/viewer.md has the format and its accuracy.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "screenlit/progress.h"
#include "screenlit/rexr.h"

namespace screenlit {

struct PublishOptions {
    int tile = 256;   ///< tile side, 64–1024, a power of two
    int grid = 97;    ///< light-grid nodes per axis over (lx, ly) ∈ [−1, 1]², 9–257, odd (the zenith a node)
    int bits = 8;     ///< per channel in the tiles: 8, or 16 (two bytes; ~2.5× the bytes, ~1/100 of the error)
};

struct PublishSummary {
    int levels = 0;
    size_t tiles = 0;
    uint64_t bytes = 0;        ///< of everything written
    double rmse_added = 0.0;   ///< relit RMSE (0–255, scene-linear) the tiles' codes add at the file's sampled lights (full resolution, every 8th row)
    std::vector<std::string> modes;
    int bits = 8;              ///< of the tiles: 16 for a file with a reflectance layer, whatever was asked
};

/// The modes the published page relights (point modes: no neighbourhood filters in the browser).
const std::vector<std::string>& PublishedModes();

/// Writes model.json, lights.bin and tiles/L/X_Y.png into `dir` (an existing empty folder)
/// from `reader`; `name` is what the page shows as the file's name. Throws Error "NAME: …".
PublishSummary PublishModel(RelightableReader& reader, const std::string& name, const std::string& dir,
                            const PublishOptions& opt, const ProgressFn& progress = {});

/// `publish --iiif`: where the site will be served, and the tiles' side.
struct IiifOptions {
    std::string base_url;  ///< absolute (IIIF ids are URLs): "https://museum.example/coin/"
    int tile = 256;
};

struct IiifSummary {
    int images = 0;
    size_t files = 0;
    uint64_t bytes = 0;
};

/// Error unless `url` is an absolute http(s) URL without a query or fragment (what IIIF ids are
/// made from; the site's folder is its last path segment or below it).
void CheckIiifBaseUrl(const std::string& url);

/// The profile URI of the model.json a published manifest links in seeAlso (docs/viewer.md).
inline constexpr const char* kIiifModelProfile = "urn:x-screenlit:published-model:1";

/// Writes `dir`/iiif/{preview,albedo,normal}/ (IIIF Image API 3 level-0 static tiles: info.json,
/// REGION/W,H/0/default.jpg, full/W,H and full/max up to 2048 px a side) and `dir`/manifest.json
/// (Presentation 3: one canvas painted with a Choice of the three, `annotations` (a checked
/// annotation page, "" for none) on it, the page in `rendering`, model.json in `seeAlso`).
IiifSummary PublishIiif(RelightableReader& reader, const std::string& name, const std::string& dir,
                        const IiifOptions& opt, const std::string& annotations, const ProgressFn& progress = {});

}  // namespace screenlit
