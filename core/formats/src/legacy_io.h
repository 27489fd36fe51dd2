// SPDX-License-Identifier: MIT
// screenlit (private to formats) — what the readers and writers of the RTI ecosystem's files
// share (rti.cpp, ptm.cpp, relight_web.cpp, legacy_io.cpp): the reader over quantised planes,
// the header's defaults, a text cursor and number parsing with range checks, the screenlit
// comment they carry, and the writers' bands, ranges and quantisation.
#pragma once

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <functional>
#include <memory>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/rti_formats.h"

namespace screenlit {
namespace legacy_io {


// One quantised coefficient plane in the file's bytes, addressed top row first:
// value(x, y) = byte(origin + y·row_stride + x·px_stride) · mul + add.
struct PlaneRef {
    const uint8_t* origin = nullptr;
    ptrdiff_t px_stride = 1, row_stride = 0;
    float mul = 1.0f, add = 0.0f;
    float At(int x, int y) const { return float(origin[ptrdiff_t(y) * row_stride + ptrdiff_t(x) * px_stride]) * mul + add; }
};

// A reader over quantised planes: the .rti, .ptm and web readers only fill these.
class QuantizedReader final : public RelightableReader {
public:
    RexrHeader header;
    std::string name;
    std::vector<uint8_t> file;                    // the raw file (raw bodies point into it)
    std::vector<std::vector<uint8_t>> decoded;    // decoded JPEG planes
    bool lrgb = false;
    std::vector<PlaneRef> coeff;  // [term·3 + channel]; for LRGB: [term] luminance (÷255)
    std::vector<PlaneRef> rgb;    // LRGB chroma, ÷255
    std::vector<std::pair<size_t, PlaneRef>> extra;  // planes added to coeff[first] (relight's ycc chroma)

    const RexrHeader& Header() const override { return header; }
    void ReadBand(int y0, int rows, RexrBand& b, unsigned /*parts: every part is derived*/) override {
        const RexrHeader& H = header;
        if (y0 < 0 || rows < 1 || int64_t(y0) + rows > H.height)
            throw Error(name + ": rows out of range");
        const int T = H.Terms();
        b.Resize(y0, rows, H.width, T);
        const size_t px = b.Pixels();
        ParallelFor(0, rows, [&](int64_t r) {
            const int y = y0 + int(r);
            for (int x = 0; x < H.width; ++x) {
                const size_t p = size_t(r) * H.width + x;
                for (int k = 0; k < T; ++k)
                    for (int c = 0; c < 3; ++c)
                        b.coeff[(size_t(k) * 3 + c) * px + p] =
                            lrgb ? coeff[size_t(k)].At(x, y) * rgb[size_t(c)].At(x, y) : coeff[size_t(k) * 3 + c].At(x, y);
                for (const auto& [i, ref] : extra)
                    b.coeff[i * px + p] += ref.At(x, y);
            }
        });
        DeriveLambertian(H, b);
    }
};

RexrHeader LegacyHeader(const char* format, int w, int h);

// ---- text cursor over a header --------------------------------------------------------

struct Cursor {
    const std::vector<uint8_t>& b;
    size_t pos = 0;
    const std::string& name;

    bool AtEnd() const { return pos >= b.size(); }
    // One line without its "\n" / "\r\n" and trailing blanks; at most 4096 bytes.
    std::string Line() {
        std::string s;
        while (pos < b.size() && b[pos] != '\n') {
            if (s.size() >= 4096)
                throw Error(name + ": header line longer than 4096 bytes (not a text header)");
            s.push_back(char(b[pos++]));
        }
        if (pos >= b.size())
            throw Error(name + ": truncated header");
        ++pos;
        while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t'))
            s.pop_back();
        return s;
    }
    // One whitespace-separated token (at most 64 bytes).
    std::string Token() {
        while (pos < b.size() && std::isspace(b[pos]))
            ++pos;
        std::string s;
        while (pos < b.size() && !std::isspace(b[pos])) {
            if (s.size() >= 64)
                throw Error(name + ": malformed header (a token longer than 64 bytes)");
            s.push_back(char(b[pos++]));
        }
        if (s.empty())
            throw Error(name + ": truncated header");
        return s;
    }
    // Skips blanks to the end of the current line (the binary body starts after it).
    void EndLine() {
        while (pos < b.size() && (b[pos] == ' ' || b[pos] == '\t' || b[pos] == '\r'))
            ++pos;
        if (pos >= b.size() || b[pos] != '\n')
            throw Error(name + ": malformed header (expected the end of a line)");
        ++pos;
    }
};

long ParseInt(const std::string& s, long lo, long hi, const std::string& name, const char* what);
double ParseFloat(const std::string& s, const std::string& name, const char* what);
std::vector<std::string> SplitWords(const std::string& s);
float LittleFloat(const uint8_t* p);
// "#screenlit colorSpace=… defaultLight=x,y,z sampledConeDeg=… blendWidthDeg=… sampledHull=x,y,z;…"
// A comment: anything it does not understand is ignored (the file stays readable).
void ParseScreenlitComment(const std::string& line, RexrHeader& H);

/// relight's web format: a folder holding info.json (or the info.json itself).
std::unique_ptr<RelightableReader> OpenRelightWeb(const std::string& path);

constexpr int kWriteBand = 64;

// The writers' one walk over the coefficient bands: f(y0, rows, pixels, coeff).
template <class F>
void ForEachBand(const LegacyWriteInfo& info, const CoeffBandFn& band, F&& f) {
    std::vector<float> coeff;
    for (int y0 = 0; y0 < info.height; y0 += kWriteBand) {
        const int rows = std::min(kWriteBand, info.height - y0);
        band(y0, rows, coeff);
        f(y0, rows, size_t(rows) * info.width, coeff);
    }
}

// Per-term [min, max] over all pixels and channels (.rti, .ptm), or per term and channel (web).
std::vector<std::pair<float, float>> Ranges(const LegacyWriteInfo& info, const CoeffBandFn& band, bool per_channel);
uint8_t Quantize(double v, QuantReport& q);
std::string ScreenlitComment(const LegacyWriteInfo& info);
void PutFloat(std::ostream& out, float f);
// A file written through a staged (temporary) name: `body` streams into it; renamed at the end.
void WriteStagedFile(const std::string& path, bool force, const std::function<void(std::ostream&)>& body);

}  // namespace legacy_io
}  // namespace screenlit
