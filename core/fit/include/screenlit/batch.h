// SPDX-License-Identifier: MIT
// screenlit — fitting many captures (`screenlit batch`, docs/cluster.md): which captures the
// arguments name, the fingerprint of a capture's inputs, and the JSON record each fit job
// writes beside its .rexr (what a rerun and `batch --status` read).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "screenlit/light_set.h"

namespace screenlit {

struct BatchCapture {
    std::string name;      ///< the output's stem: DIR/<name>.rexr, DIR/<name>.json
    std::string manifest;  ///< the capture.json or .lp to fit
};

/// The captures named by `args`: capture.json or .lp files, folders holding one (capture.json
/// first, else a single .lp), and "@FILE" lists of such (one per line; blank lines and lines
/// starting with # skipped; relative to the list's folder). Names are the manifest's stem
/// (capture.json: its folder's name); two captures with one name, or one capture named twice,
/// are an Error naming them.
std::vector<BatchCapture> ResolveCaptures(const std::vector<std::string>& args);

/// A fingerprint (hex) of everything a fit reads: the manifest's bytes, every photo's, the
/// black frame's and the colour calibration's. A changed photo changes it; a touched one does not.
std::string InputsHash(const LightSet& set);
/// A fingerprint (hex) of a text (the fit's options as the job runs them).
std::string TextHash(const std::string& text);

/// What a fit job leaves beside its output: written when it starts ("running") and when it
/// ends ("done" or "failed" with the one-line reason). A job killed outright stays "running".
struct BatchRecord {
    std::string name, input, output;
    std::string status;          ///< running, done, failed
    std::string reason;          ///< failed: the error's line
    std::string inputs_hash, options_hash;
    std::string job;             ///< "slurm:JOBID" (array jobs "slurm:A_T") or "local:PID@HOST"
    std::string host;
    std::string started, finished;  ///< ISO 8601, UTC
    double wall_s = 0.0, peak_rss_mib = 0.0, fit_rmse = 0.0;
    uint64_t bytes = 0;          ///< the .rexr's size
    int width = 0, height = 0, photos = 0, order = 0;
};

/// Writes `r` to `path` (staged: a reader never sees half a record). Throws Error.
void WriteBatchRecord(const std::string& path, const BatchRecord& r);
/// Reads a record; false when there is none. A damaged one is an Error naming the file.
bool ReadBatchRecord(const std::string& path, BatchRecord& r);

/// Now, as ISO 8601 UTC ("2026-12-17T13:05:00Z").
std::string UtcNow();

}  // namespace screenlit
