// SPDX-License-Identifier: MIT
#include "colour_args.h"

namespace screenlit::cli {

void AddColourOptions(CLI::App& cmd, std::string& colorspace, std::string& ocio_config, const std::string& fallback) {
    cmd.add_option("--input-colorspace", colorspace,
                   "decode the photos as sRGB, linear, or a colour space of --ocio-config (default: " + fallback + ")");
    cmd.add_option("--ocio-config", ocio_config,
                   "an OCIO config whose colour space --input-colorspace names (e.g. from screenlit graycard; "
                   "default: $OCIO)");
}

}  // namespace screenlit::cli
