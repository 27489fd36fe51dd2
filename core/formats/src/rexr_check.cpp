// SPDX-License-Identifier: MIT
// The check of a .rexr's headers before OpenEXR opens it (rexr_layout.h).
#include <algorithm>
#include <cstdint>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "rexr_layout.h"
#include "screenlit/error.h"

namespace screenlit {
namespace rexr_layout {

namespace {

// Reads every part's header with nothing but bounded reads and seeks, and checks them
// before OpenEXR sees the file: OpenEXR sizes its chunk-offset tables and line buffers from
// the headers while opening (8 MB for a 307-byte file claiming 10^6 x 10^6 pixels; hundreds
// of MB for a tiny file claiming 65536 pixels wide), and that must not happen for a file
// that cannot hold what it claims. The bound: no EXR compression stores more than 4096
// bytes of pixels per byte of file (zlib's deflate, under ZIP, PIZ's Huffman stage and DWA,
// stops near 1032:1; RLE at 64:1), plus 1 MiB of slack.
constexpr int64_t kMaxExrExpansion = 4096;
constexpr int kMaxParts = 16;

// Scanlines per chunk of each compression (OpenEXR's numLinesInBuffer); 0 = unknown.
int LinesPerChunk(int compression) {
    static const int kLines[] = {1, 1, 1, 16, 32, 16, 32, 32, 32, 256};  // NONE … DWAB
    return compression >= 0 && compression < int(sizeof kLines / sizeof kLines[0]) ? kLines[compression] : 0;
}

// The chunks (tiles) of a tiled part: every level of its level mode (the tiledesc's low nibble:
// one level, mip-map, rip-map; the high nibble rounds level sizes down or up); -1 if unknown.
int64_t TileCount(int64_t w, int64_t h, uint32_t tx, uint32_t ty, int mode) {
    const int levels_mode = mode & 0x0f, round_up = (mode >> 4) & 1;
    auto levels = [&](int64_t size) {
        int n = 0;
        for (int64_t s = size; s > 1; s = round_up ? (s + 1) / 2 : s / 2)
            ++n;
        return n + 1;
    };
    auto level_size = [&](int64_t size, int l) {
        int64_t s = size;
        for (int k = 0; k < l; ++k)
            s = round_up ? (s + 1) / 2 : s / 2;
        return std::max<int64_t>(1, s);
    };
    auto tiles = [&](int64_t lw, int64_t lh) { return ((lw + tx - 1) / tx) * ((lh + ty - 1) / ty); };
    switch (levels_mode) {
    case 0: return tiles(w, h);
    case 1: {
        int64_t n = 0;
        for (int l = 0, L = levels(std::max(w, h)); l < L; ++l)
            n += tiles(level_size(w, l), level_size(h, l));
        return n;
    }
    case 2: {
        int64_t n = 0;
        for (int lx = 0, Lx = levels(w); lx < Lx; ++lx)
            for (int ly = 0, Ly = levels(h); ly < Ly; ++ly)
                n += tiles(level_size(w, lx), level_size(h, ly));
        return n;
    }
    default: return -1;
    }
}

uint32_t U32(const unsigned char* r) {
    return uint32_t(r[0]) | uint32_t(r[1]) << 8 | uint32_t(r[2]) << 16 | uint32_t(r[3]) << 24;
}

// What the check needs of one part's header.
struct PartHeader {
    int64_t width = 0, height = 0, bytes_per_pixel = 0, chunk_count = -1;
    int compression = -1;
    std::string type;
    uint32_t tile_x = 0, tile_y = 0;
    int tile_mode = 0;
};

// The walk over a file's headers: one attribute at a time, a part at a time.
class HeaderWalk {
public:
    explicit HeaderWalk(const std::string& path) : m_path(path), m_in(path, std::ios::binary) {
        m_in.seekg(0, std::ios::end);
        m_size = int64_t(m_in.tellg());
        m_in.seekg(0);
    }
    void Run();

private:
    [[noreturn]] void Fail(const std::string& what) const { throw Error(m_path + ": " + what); }
    void Read(void* to, std::streamsize n) { m_in.read(static_cast<char*>(to), n); }
    std::string ReadString(const char* what);
    // One part's header; false when it is the empty header that ends a multi-part file's list.
    bool ReadPart(int part, PartHeader& p);
    // One attribute's value, read or skipped; `size` checked against the file already.
    void ReadValue(const std::string& name, const std::string& type, int64_t size, PartHeader& p);
    void ReadChannelList(const std::string& name, int64_t size, PartHeader& p);
    // A multi-part file's part: the chunk count its data window and compression (or tiling) give.
    void CheckChunks(int part, const PartHeader& p);

    const std::string& m_path;
    std::ifstream m_in;
    int64_t m_size = 0;
    bool m_multi = false;
    size_t m_max_name = 31;
};

std::string HeaderWalk::ReadString(const char* what) {
    std::string str;
    for (char c; m_in.get(c) && c != 0;) {
        if (str.size() >= m_max_name)
            Fail("corrupt EXR: an attribute " + std::string(what) + " longer than " + std::to_string(m_max_name) +
                 " characters");
        str.push_back(c);
    }
    if (!m_in)
        Fail("corrupt EXR: the header is cut short");
    return str;
}

void HeaderWalk::ReadChannelList(const std::string& name, int64_t size, PartHeader& p) {
    // name\0 (1..max_name), int32 pixel type (0 uint, 1 half, 2 float), uint8 pLinear,
    // 3 reserved, int32 x and y sampling; then an empty name, the attribute's last byte.
    if (size > 64 * 1024)
        Fail("corrupt EXR: a channel list of " + std::to_string(size) + " bytes");
    std::vector<unsigned char> list(size_t(size), 0);
    Read(list.data(), size);
    size_t at = 0;
    int64_t bpp = 0;
    bool ok = size > 0;
    while (ok && at < list.size() && list[at] != 0) {
        const size_t start = at;
        while (at < list.size() && list[at] != 0)
            ++at;
        if (at - start > m_max_name || at + 17 > list.size() || U32(&list[at + 1]) > 2) {
            ok = false;
            break;
        }
        bpp += U32(&list[at + 1]) == 1 ? 2 : 4;
        at += 17;
    }
    if (!ok || at != list.size() - 1)
        Fail("corrupt EXR: malformed channel list " + name);
    if (name == "channels")
        p.bytes_per_pixel = bpp;
}

void HeaderWalk::ReadValue(const std::string& name, const std::string& atype, int64_t size, PartHeader& p) {
    // OpenEXR reads a value of a fixed-size type by its type, whatever the size field says, and a
    // channel list or preview by its contents: a size that disagrees puts OpenEXR's parse out of
    // step with the file (the fuzzer found a 5 KB file whose misread header made it allocate
    // 2 GB). Sizes must agree, as OpenEXR writes them.
    static const std::pair<const char*, int> kFixedSizes[] = {
        {"box2i", 16}, {"box2f", 16}, {"int", 4},   {"float", 4},      {"double", 8},    {"v2i", 8},
        {"v2f", 8},    {"v2d", 16},   {"v3i", 12},  {"v3f", 12},       {"v3d", 24},      {"compression", 1},
        {"lineOrder", 1}, {"envmap", 1}, {"deepImageState", 1}, {"chromaticities", 32}, {"tiledesc", 9},
        {"rational", 8},  {"timecode", 8}, {"keycode", 28}, {"m33f", 36}, {"m33d", 72}, {"m44f", 64}, {"m44d", 128}};
    for (const auto& [t, n] : kFixedSizes)
        if (atype == t && size != n)
            Fail("corrupt EXR: attribute " + name + " (" + atype + ") has " + std::to_string(size) + " bytes, not " +
                 std::to_string(n));
    if (atype == "idmanifest")  // zlib-compressed, sized by its own field: never in a .rexr
        Fail("corrupt EXR: unexpected attribute " + name + " of type idmanifest");
    if (atype == "preview") {
        unsigned char raw[8];
        if (size < 8 || !m_in.read(reinterpret_cast<char*>(raw), 8) ||
            uint64_t(size) != 8 + 4 * uint64_t(U32(raw)) * U32(raw + 4))
            Fail("corrupt EXR: preview image size disagrees with its attribute's " + std::to_string(size) + " bytes");
        m_in.seekg(size - 8, std::ios::cur);
    } else if (atype == "chlist") {
        ReadChannelList(name, size, p);
    } else if (name == "dataWindow" && atype == "box2i") {
        unsigned char raw[16];
        Read(raw, 16);
        int32_t b[4];
        for (int k = 0; k < 4; ++k)
            b[k] = int32_t(U32(raw + 4 * k));
        const int64_t w = int64_t(b[2]) - b[0] + 1, h = int64_t(b[3]) - b[1] + 1;
        if (w < 1 || h < 1 || w > kRexrMaxDimension || h > kRexrMaxDimension)
            Fail("image size " + std::to_string(w) + "x" + std::to_string(h) + " out of range (1.." +
                 std::to_string(kRexrMaxDimension) + " per side)");
        p.width = w;
        p.height = h;
    } else if (name == "tiles" && atype == "tiledesc") {
        unsigned char raw[9];
        Read(raw, 9);
        const uint32_t tx = U32(raw), ty = U32(raw + 4);
        if (tx < 1 || ty < 1 || tx > uint32_t(kRexrMaxDimension) || ty > uint32_t(kRexrMaxDimension) ||
            uint64_t(tx) * ty > (uint64_t(1) << 24))
            Fail("tile size " + std::to_string(tx) + "x" + std::to_string(ty) + " out of range (at most " +
                 std::to_string(kRexrMaxDimension) + " per side, 2^24 pixels)");
        p.tile_x = tx;
        p.tile_y = ty;
        p.tile_mode = raw[8];
    } else if (name == "compression" && atype == "compression") {
        p.compression = m_in.get();
    } else if (name == "chunkCount" && atype == "int") {
        unsigned char raw[4];
        Read(raw, 4);
        p.chunk_count = int32_t(U32(raw));
    } else if (name == "type" && atype == "string" && size <= 64) {
        p.type.resize(size_t(size));
        Read(&p.type[0], size);
    } else {
        m_in.seekg(size, std::ios::cur);
    }
}

bool HeaderWalk::ReadPart(int part, PartHeader& p) {
    for (int count = 0;; ++count) {
        if (count > 100000)
            Fail("corrupt EXR: more than 100000 header attributes");
        const std::string name = ReadString("name");
        if (name.empty())
            return !(count == 0 && m_multi && part > 0);  // the empty header that ends the list
        const std::string atype = ReadString("type");
        unsigned char sz[4];
        if (!m_in.read(reinterpret_cast<char*>(sz), 4))
            Fail("corrupt EXR: the header is cut short");
        const int64_t size = int32_t(U32(sz));
        if (size < 0 || size > m_size - int64_t(m_in.tellg()))
            Fail("corrupt EXR: attribute " + name + " claims " + std::to_string(size) + " bytes, more than the file holds");
        ReadValue(name, atype, size, p);
    }
}

void HeaderWalk::CheckChunks(int part, const PartHeader& p) {
    // Every part of a multi-part file names its type and chunk count, and OpenEXR sizes the
    // part's offset table from that count: it must be the one the data window and compression
    // (or tiling) give. Scanline parts, as screenlit writes them, or tiled ones, as a file
    // retiled by iconvert has; never deep.
    if (part + 1 > kMaxParts)
        Fail("corrupt EXR: more than " + std::to_string(kMaxParts) + " parts");
    int64_t expect = 0;
    if (p.type == "scanlineimage") {
        const int lines = LinesPerChunk(p.compression);
        if (lines == 0)
            Fail("part " + std::to_string(part) + ": unknown compression " + std::to_string(p.compression));
        expect = (p.height + lines - 1) / lines;
    } else if (p.type == "tiledimage" && p.tile_x > 0) {
        expect = TileCount(p.width, p.height, p.tile_x, p.tile_y, p.tile_mode);
        if (expect < 0)
            Fail("part " + std::to_string(part) + ": unknown tile level mode " + std::to_string(p.tile_mode));
    } else if (p.type == "tiledimage") {
        Fail("corrupt EXR: tiled part " + std::to_string(part) + " without its tile description");
    } else {
        Fail("part " + std::to_string(part) + " is of type '" + p.type.substr(0, 64) +
             "', not a scanline or tiled image (a .rexr has no deep parts)");
    }
    if (p.chunk_count != expect)
        Fail("corrupt EXR: part " + std::to_string(part) + " claims " + std::to_string(p.chunk_count) + " chunks, its " +
             std::to_string(p.width) + "x" + std::to_string(p.height) + " pixels make " + std::to_string(expect));
}

void HeaderWalk::Run() {
    unsigned char v[8];
    if (!m_in.read(reinterpret_cast<char*>(v), 8))
        Fail("corrupt EXR: the header is cut short");
    // The version field: the format version in the low byte, flags above (bit 9 tiled,
    // 10 long names, 11 deep data, 12 multi-part).
    const uint32_t flags = uint32_t(v[5]) << 8 | uint32_t(v[6]) << 16 | uint32_t(v[7]) << 24;
    if (v[4] != 2)
        Fail("corrupt EXR: file format version " + std::to_string(v[4]) + " (OpenEXR writes 2)");
    if (flags & 0x800)  // bit 11: deep data
        Fail("a deep EXR, not a .rexr");
    m_multi = flags & 0x1000;
    m_max_name = (flags & 0x400) ? 255 : 31;
    int64_t claimed = 0, chunks = 0;
    std::string first_claim;  // the first part's claim, as the error names it for one-part files
    int parts = 0;
    for (int part = 0;; ++part) {
        PartHeader p;
        if (!ReadPart(part, p))
            break;
        // The end of one part's header (a missing data window is OpenEXR's error to report).
        claimed += p.width * p.height * p.bytes_per_pixel;  // ≤ 16 parts · 2^16 · 2^16 · 4 · 4097
        if (part == 0)
            first_claim = std::to_string(p.width) + "x" + std::to_string(p.height) + " pixels of " +
                          std::to_string(p.bytes_per_pixel) + " bytes";
        parts = part + 1;
        if (!m_multi)
            break;
        CheckChunks(part, p);
        chunks += p.chunk_count;
    }
    if (claimed > kMaxExrExpansion * m_size + (int64_t(1) << 20) || 8 * chunks > m_size)
        Fail("corrupt EXR: claims " +
             (parts == 1 ? first_claim
                         : std::to_string(claimed) + " bytes of pixels in " + std::to_string(chunks) + " chunks of " +
                               std::to_string(parts) + " parts") +
             ", more than a file of " + std::to_string(m_size) + " bytes can hold");
}

}  // namespace

void CheckExrHeaderBeforeOpening(const std::string& path) { HeaderWalk(path).Run(); }

}  // namespace rexr_layout
}  // namespace screenlit
