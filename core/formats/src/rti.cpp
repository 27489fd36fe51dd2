// SPDX-License-Identifier: MIT
// .rti (HSH 1.2): the reader and the writer.
#include "legacy_io.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "compact_basis.h"
#include "jpeg_codec.h"
#include "json_reader.h"
#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/ptm_jpeg.h"
#include "screenlit/relight.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace fs = std::filesystem;
using namespace legacy_io;

// ---- .rti ------------------------------------------------------------------------------

std::unique_ptr<RelightableReader> ParseRtiBytes(std::vector<uint8_t> bytes, const std::string& name) {
    auto r = std::make_unique<QuantizedReader>();
    r->name = name;
    r->file = std::move(bytes);
    const std::vector<uint8_t>& b = r->file;
    Cursor cur{b, 0, name};
    if (b.size() < 7 || std::memcmp(b.data(), "#HSH1.2", 7) != 0)
        throw Error(name + ": not an HSH .rti file (it must start with #HSH1.2)");
    cur.Line();
    RexrHeader H = LegacyHeader("rti", 0, 0);
    std::string line;
    for (int n = 0;; ++n) {
        if (n > 100000)
            throw Error(name + ": more than 100000 comment lines");
        line = cur.Line();
        if (line.empty() || line[0] != '#')
            break;
        if (line.rfind("#screenlit ", 0) == 0)
            ParseScreenlitComment(line, H);
    }
    const long type = ParseInt(line, 0, 1000, name, "RTI type");
    if (type != 3)
        throw Error(name + ": RTI type " + std::to_string(type) + " is not supported (only 3 = HSH)");
    std::vector<std::string> w = SplitWords(cur.Line());
    if (w.size() != 3)
        throw Error(name + ": expected 'width height channels' on the third header line");
    const long W = ParseInt(w[0], 1, kRtiMaxDimension, name, "width");
    const long Hh = ParseInt(w[1], 1, kRtiMaxDimension, name, "height");
    if (ParseInt(w[2], 1, 1000, name, "channels") != 3)
        throw Error(name + ": channels " + w[2] + " is not supported (3)");
    w = SplitWords(cur.Line());
    if (w.size() < 1)
        throw Error(name + ": expected 'terms basis_type element_size'");
    long T = ParseInt(w[0], 1, 1000, name, "terms");
    if (T == 1) T = 4;  // legacy headers (RTIViewer)
    if (T == 2) T = 9;
    if (T != 4 && T != 9 && T != 16)
        throw Error(name + ": " + std::to_string(T) + " terms is not supported (4, 9 or 16)");
    if (w.size() >= 3 && w[2] != "1")
        throw Error(name + ": element size " + w[2] + " is not supported (1 byte per coefficient)");
    const uint64_t body = 8 * uint64_t(T) + uint64_t(W) * uint64_t(Hh) * 3 * uint64_t(T);
    if (b.size() - cur.pos < body)
        throw Error(name + ": truncated: " + std::to_string(W) + "x" + std::to_string(Hh) + " x " + std::to_string(T) +
                    " terms needs " + std::to_string(body) + " bytes after the header, the file has " +
                    std::to_string(b.size() - cur.pos));
    H.width = int(W);
    H.height = int(Hh);
    H.order = T == 4 ? 1 : T == 9 ? 2 : 3;
    const uint8_t* base = b.data() + cur.pos;
    const uint8_t* data = base + 8 * T;
    for (long t = 0; t < T; ++t) {
        const float scale = LittleFloat(base + 4 * t), bias = LittleFloat(base + 4 * (T + t));
        if (!std::isfinite(scale) || !std::isfinite(bias) || std::fabs(scale) > 1e6f || std::fabs(bias) > 1e6f)
            throw Error(name + ": scale/bias of term " + std::to_string(t) + " is not a finite number within 1e6");
    }
    r->coeff.resize(size_t(T) * 3);
    for (long t = 0; t < T; ++t)
        for (int c = 0; c < 3; ++c) {
            PlaneRef& p = r->coeff[size_t(t) * 3 + c];
            p.origin = data + size_t(c) * T + t;
            p.px_stride = 3 * T;
            p.row_stride = ptrdiff_t(W) * 3 * T;
            p.mul = LittleFloat(base + 4 * t) / 255.0f;
            p.add = LittleFloat(base + 4 * (T + t));
        }
    r->header = H;
    return r;
}


QuantReport WriteRti(const std::string& path, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force) {
    const int T = info.terms;
    if (T != 4 && T != 9 && T != 16)
        throw Error(path + ": .rti holds 4, 9 or 16 HSH terms, not " + std::to_string(T));
    const auto range = Ranges(info, band, false);
    std::vector<float> scale(static_cast<size_t>(T)), bias(static_cast<size_t>(T));
    QuantReport q;
    for (int k = 0; k < T; ++k) {
        bias[size_t(k)] = range[size_t(k)].first;
        scale[size_t(k)] = std::max(range[size_t(k)].second - range[size_t(k)].first, 1e-12f);
        q.max_step = std::max(q.max_step, double(scale[size_t(k)]) / 255.0);
    }
    WriteStagedFile(path, force, [&](std::ostream& out) {
        out << "#HSH1.2\n" << ScreenlitComment(info) << "3\n" << info.width << " " << info.height << " 3\n" << T << " 2 1\n";
        for (float v : scale)
            PutFloat(out, v);
        for (float v : bias)
            PutFloat(out, v);
        // Rows top-down; per pixel T bytes of R, then G, then B.
        std::vector<uint8_t> row(size_t(info.width) * 3 * T);
        ForEachBand(info, band, [&](int, int rows, size_t px, const std::vector<float>& coeff) {
            for (int r = 0; r < rows; ++r) {
                for (int x = 0; x < info.width; ++x)
                    for (int c = 0; c < 3; ++c)
                        for (int k = 0; k < T; ++k) {
                            const float v = coeff[(size_t(k) * 3 + c) * px + size_t(r) * info.width + x];
                            row[(size_t(x) * 3 + c) * T + k] = Quantize((v - bias[size_t(k)]) / scale[size_t(k)] * 255.0, q);
                        }
                out.write(reinterpret_cast<const char*>(row.data()), std::streamsize(row.size()));
            }
        });
    });
    return q;
}


}  // namespace screenlit
