// SPDX-License-Identifier: MIT
// screenlit (private) — 8-bit JPEG through libjpeg(-turbo) directly: streams in memory for the
// planes embedded in .ptm files and relight's web format (not through OpenImageIO: the OIIO
// plugin must not open other ImageInputs from its own open(), OIIO's registry lock), and photo
// files read row by row for the fit (OIIO 2.4's JPEG reader, one scanline per call through
// its own source manager, took 0.20 s per 12 MP photo where libjpeg-turbo itself takes 0.073).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace screenlit {

/// Decodes a JPEG stream that must be exactly width × height with `channels` (1 or 3)
/// components; throws Error("<what>: …") otherwise, before allocating its pixels.
std::vector<uint8_t> DecodeJpeg(const uint8_t* data, size_t size, int width, int height, int channels,
                                const std::string& what);

/// Encodes width × height × channels (1 or 3) bytes, top row first.
std::vector<uint8_t> EncodeJpeg(const uint8_t* pixels, int width, int height, int channels, int quality);

/// A JPEG photo read in rows top to bottom, with libjpeg-turbo's fast skip for rows not
/// wanted; reading rows above the last one read starts the decode again. 8-bit RGB or gray
/// (the file's own components); Error "PATH: …" on a corrupt or unsupported file.
class JpegRowReader {
public:
    /// Opens `path`; false (and no error) when it is not a plain JPEG this reader takes
    /// (not baseline/progressive YCbCr/RGB/gray, or not `width` × `height`): use OIIO then.
    static std::unique_ptr<JpegRowReader> Open(const std::string& path, int width, int height);
    ~JpegRowReader();
    /// Rows [y0, y0 + rows) as width × channels bytes each.
    void ReadRows(int y0, int rows, uint8_t* dest);

private:
    struct State;
    JpegRowReader() = default;
    void Start();
    std::string m_path;
    int m_width = 0, m_height = 0, m_channels = 0;
    std::unique_ptr<State> m;
};

}  // namespace screenlit
