// SPDX-License-Identifier: MIT
// screenlit CLI — the photos' colour decoding options, one declaration for every command that
// reads photos (fit, batch, adapt, capture, eval, study): --input-colorspace and --ocio-config.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace screenlit::cli {

/// Adds --input-colorspace (into `colorspace`) and --ocio-config (into `ocio_config`);
/// `fallback` says what the photos are decoded as without them.
void AddColourOptions(CLI::App& cmd, std::string& colorspace, std::string& ocio_config, const std::string& fallback);

}  // namespace screenlit::cli
