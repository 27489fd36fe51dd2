// SPDX-License-Identifier: MIT
// screenlit — what `screenlit view` renders from: a relightable's model parts (planes or
// coefficients, normal, albedo, height) as a pyramid of 2×2-averaged levels held in memory
// within a budget, the finer levels read from the file on demand for the region in view.
// A view is relit on the server at the window's own resolution (docs/viewer.md says why), by
// RelightRegion: the same pixels as `relight` and the plugin.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "screenlit/enhance.h"
#include "screenlit/progress.h"
#include "screenlit/rexr.h"

namespace screenlit {

/// One view: the window's pixels (out_w × out_h) showing the image from (x0, y0) (image
/// pixels, top left) at `scale` image pixels per window pixel.
struct ViewRequest {
    double x0 = 0, y0 = 0, scale = 1;
    int out_w = 0, out_h = 0;
    Vec3 light{0, 0, 1};
    RelightMode mode;
    ModeParams params;
    double intensity = 1.0;
};

/// Error unless the window is 1–8192 a side and at most 3840×2160 pixels, and the position
/// and scale are finite and sane (what Render checks first; a server checks it to answer 400).
void CheckViewRequest(const ViewRequest& r);

/// The rendered view: display-encoded RGBA8 (EncodeForDisplay; alpha 0 outside the image),
/// the pyramid level it came from, and whether it came from the file's overview while the
/// model loads (provisional: the same view is sharper once Loaded()).
struct ViewPixels {
    int width = 0, height = 0, level = 0;
    bool provisional = false;
    std::vector<uint8_t> rgba;
};

class ViewPyramid {
public:
    /// Takes the reader; keeps levels in memory while their total stays under budget_bytes
    /// (the coarsest first); nothing is read until Load().
    ViewPyramid(std::unique_ptr<RelightableReader> reader, const std::string& path, uint64_t budget_bytes);
    ~ViewPyramid();
    const RexrHeader& Header() const;
    /// Reads the file's overview part (a large .rexr's: the model at level L = overview_level,
    /// docs/format.md; ~1/16 of the file or less): what Render relights, in every mode, while
    /// Load runs. Files without one (small or older ones, .rti, .ptm, relight folders) do nothing.
    void LoadOverview();
    /// Reads the whole file once, band by band, into the kept levels (the progress is
    /// LoadedRows()). Throws Error "PATH: …" on a read failure. May run on another thread
    /// than Render (which relights the overview, or says "loading", until it is done).
    void Load(const ProgressFn& progress = {});
    int LoadedRows() const { return loaded_rows_.load(); }
    bool Loaded() const { return loaded_.load(); }
    int Levels() const;         ///< 0 = full resolution … the last ≤ 256 px a side
    int FinestKept() const;     ///< the finest level held in memory (finer: read on demand)
    uint64_t KeptBytes() const; ///< memory of the kept levels
    /// Renders a view: after Load(); before it from the overview (ViewPixels::provisional), else
    /// Error "loading". One at a time (callers are serialised inside). The model data for a view
    /// (gathered at the window's pixels) is cached, so a light or mode change repaints without
    /// touching the file.
    ViewPixels Render(const ViewRequest& r);
    /// After the file was rewritten with the same model (CopyRexr with a header edit: the
    /// viewer's stored scale), reads from the new file: its header is Header() from now on (the
    /// old reader stays alive, so references to the old header stay valid). Only once Loaded().
    void Reopen(std::unique_ptr<RelightableReader> reader);
    /// The stored height layer along the segment (x0, y0)–(x1, y1) (image pixels, centres at
    /// +0.5): `samples` values (2–4096), bilinear between level-0 pixels read from the file (the
    /// rows the segment spans, the height part only). Error when the file has no height layer.
    std::vector<float> HeightProfile(double x0, double y0, double x1, double y1, int samples);

private:
    struct Impl;
    std::unique_ptr<Impl> m;
    std::atomic<int> loaded_rows_{0};
    std::atomic<bool> loaded_{false};
    std::atomic<bool> overview_{false};
};

}  // namespace screenlit
