// SPDX-License-Identifier: MIT
// screenlit (private) — 8-bit JPEG streams in memory through libjpeg, for the planes
// embedded in .ptm files and relight's web format. Not through OpenImageIO: the OIIO
// plugin must not open other ImageInputs from its own open() (OIIO's registry lock).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace screenlit {

/// Decodes a JPEG stream that must be exactly width × height with `channels` (1 or 3)
/// components; throws Error("<what>: …") otherwise, before allocating its pixels.
std::vector<uint8_t> DecodeJpeg(const uint8_t* data, size_t size, int width, int height, int channels,
                                const std::string& what);

/// Encodes width × height × channels (1 or 3) bytes, top row first.
std::vector<uint8_t> EncodeJpeg(const uint8_t* pixels, int width, int height, int channels, int quality);

}  // namespace screenlit
