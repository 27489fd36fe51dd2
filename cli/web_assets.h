// SPDX-License-Identifier: MIT
// screenlit CLI — the capture page's files (web/), embedded at build time.
#pragma once

#include <cstddef>

namespace screenlit::cli {

struct WebAsset {
    const char* name;  ///< file name, e.g. "capture.js"
    const char* type;  ///< Content-Type
    const unsigned char* data;
    size_t size;
};

extern const WebAsset kWebAssets[];
extern const size_t kWebAssetCount;

}  // namespace screenlit::cli
