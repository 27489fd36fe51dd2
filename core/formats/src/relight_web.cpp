// SPDX-License-Identifier: MIT
// relight's web format (info.json + plane_N.jpg): the reader and the writer.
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

namespace legacy_io {

std::unique_ptr<RelightableReader> OpenRelightWeb(const std::string& path) {
    const fs::path dir = fs::is_directory(path) ? fs::path(path) : fs::path(path).parent_path();
    const std::string info = (dir / "info.json").string();
    if (!fs::exists(info))
        throw Error(path + ": not a relight web folder (no info.json)");
    const std::vector<uint8_t> text = ReadFileBytes(info, 1 << 24);
    const nlohmann::json j = JsonReader::ParseText(std::string(text.begin(), text.end()), info);
    const JsonReader J(j, info);
    const int W = J.At("width").Int(1, kRtiMaxDimension), Hh = J.At("height").Int(1, kRtiMaxDimension);
    const std::string type = J.At("type").String(), cs = J.String("colorspace", "rgb");
    const std::string fmt = J.String("format", "jpg");
    if (fmt != "jpg")
        J.At("format").Fail("'" + fmt + "' is not supported (jpg)");
    const int nplanes = J.At("nplanes").Int(1, 1000);
    auto r = std::make_unique<QuantizedReader>();
    r->name = info;
    RexrHeader H = LegacyHeader("relight-web", W, Hh);
    int terms = 0;
    if (type == "hsh" && cs == "rgb") {
        terms = nplanes / 3;
        if (nplanes % 3 || (terms != 4 && terms != 9 && terms != 16))
            J.At("nplanes").Fail(std::to_string(nplanes) + " planes is not 3 x (4, 9 or 16) HSH terms");
        H.order = terms == 4 ? 1 : terms == 9 ? 2 : 3;
    } else if (type == "ptm" && (cs == "rgb" || cs == "lrgb")) {
        if (nplanes != (cs == "rgb" ? 18 : 9))
            J.At("nplanes").Fail(std::to_string(nplanes) + " planes is not what a " + cs + " PTM has (" +
                                 (cs == "rgb" ? "18" : "9") + ")");
        H.basis = "ptm";
        terms = 6;
    } else {
        J.At("type").Fail("type '" + type + "' with colorspace '" + cs +
                          "' is not supported (hsh/rgb, ptm/rgb, ptm/lrgb)");
    }
    const JsonReader mat = J.At("materials").At(size_t(0));
    if (mat.At("scale").Size() != size_t(nplanes) || mat.At("bias").Size() != size_t(nplanes))
        mat.Fail("scale and bias must have nplanes (" + std::to_string(nplanes) + ") values");
    std::vector<float> scale(static_cast<size_t>(nplanes)), bias(static_cast<size_t>(nplanes));
    for (int p = 0; p < nplanes; ++p) {
        scale[size_t(p)] = float(mat.At("scale").At(size_t(p)).Number(-1e6, 1e6));
        bias[size_t(p)] = float(mat.At("bias").At(size_t(p)).Number(-1e6, 1e6));
    }
    const int files = (nplanes + 2) / 3;
    r->decoded.resize(size_t(files));
    for (int f = 0; f < files; ++f) {
        const std::string plane = (dir / ("plane_" + std::to_string(f) + ".jpg")).string();
        const std::vector<uint8_t> jpg = ReadFileBytes(plane, 1ull << 32);
        r->decoded[size_t(f)] = DecodeJpeg(jpg.data(), jpg.size(), W, Hh, 3, plane);
    }
    // coefficient (0..1 units) = (texel/255 − bias)·scale; plane f channel c is quantity 3f+c.
    auto ref = [&](int q) {
        PlaneRef p;
        p.origin = r->decoded[size_t(q / 3)].data() + q % 3;
        p.px_stride = 3;
        p.row_stride = ptrdiff_t(W) * 3;
        p.mul = scale[size_t(q)] / 255.0f;
        p.add = -bias[size_t(q)] * scale[size_t(q)];
        return p;
    };
    if (H.basis != "ptm") {
        for (int k = 0; k < terms; ++k)
            for (int c = 0; c < 3; ++c)
                r->coeff.push_back(ref(3 * k + c));
    } else if (cs == "rgb") {
        // relight's PTM order is 1, u, v, u², uv, v²; ours (the .ptm one) u², v², uv, u, v, 1.
        const int ours[6] = {5, 3, 4, 0, 2, 1};
        r->coeff.resize(18);
        for (int j = 0; j < 6; ++j)
            for (int c = 0; c < 3; ++c)
                r->coeff[size_t(ours[j]) * 3 + c] = ref(3 * j + c);
    } else {
        // lrgb: plane_0 = chroma (0..255), plane_1 = L(1, u, v), plane_2 = L(u², uv, v²).
        r->lrgb = true;
        const int ours[6] = {5, 3, 4, 0, 2, 1};
        r->coeff.resize(6);
        for (int j = 0; j < 6; ++j)
            r->coeff[size_t(ours[j])] = ref(3 + j);
        for (int c = 0; c < 3; ++c)
            r->rgb.push_back(ref(c));  // chroma: (texel/255 − 0)·1, already ÷255
    }
    if (auto it = j.find("lights"); it != j.end() && it->is_array() && it->size() % 3 == 0 && it->size() <= 3 * 100000)
        for (size_t i = 0; i + 2 < it->size(); i += 3)
            if ((*it)[i].is_number() && (*it)[i + 1].is_number() && (*it)[i + 2].is_number()) {
                const Vec3 l((*it)[i].get<double>(), (*it)[i + 1].get<double>(), (*it)[i + 2].get<double>());
                if (IsFinite(l) && Length(l) > 1e-6)
                    H.light_directions.push_back(Normalize(l));
            }
    r->header = H;
    return r;
}


}  // namespace legacy_io

QuantReport WriteRelightWeb(const std::string& dir, const LegacyWriteInfo& info, const CoeffBandFn& band, bool force) {
    const int T = info.terms;
    if (T != 4 && T != 9)
        throw Error(dir + ": relight's web format holds 4 or 9 HSH terms, not " + std::to_string(T));
    const auto range = Ranges(info, band, true);  // [term·3 + c]
    // relight: coefficient = (texel/255 − bias)·scale  →  scale = max − min, bias = −min/scale.
    const int nplanes = 3 * T;
    std::vector<double> scale(static_cast<size_t>(nplanes)), bias(static_cast<size_t>(nplanes));
    QuantReport q;
    for (int p = 0; p < nplanes; ++p) {
        scale[size_t(p)] = std::max(double(range[size_t(p)].second) - range[size_t(p)].first, 1e-9);
        bias[size_t(p)] = -range[size_t(p)].first / scale[size_t(p)];
        q.max_step = std::max(q.max_step, scale[size_t(p)] / 255.0);
    }
    const size_t WH = size_t(info.width) * info.height;
    std::vector<std::vector<uint8_t>> planes(size_t(T), std::vector<uint8_t>(WH * 3));
    ForEachBand(info, band, [&](int y0, int, size_t px, const std::vector<float>& coeff) {
        for (int k = 0; k < T; ++k)
            for (int c = 0; c < 3; ++c) {
                const size_t p = size_t(k) * 3 + c;
                for (size_t i = 0; i < px; ++i)
                    planes[size_t(k)][(size_t(y0) * info.width + i) * 3 + c] =
                        Quantize((coeff[p * px + i] / scale[p] + bias[p]) * 255.0, q);
            }
    });
    StagedDir staged(dir, force);
    for (int k = 0; k < T; ++k) {
        const std::vector<uint8_t> jpg = EncodeJpeg(planes[size_t(k)].data(), info.width, info.height, 3, info.jpeg_quality);
        std::ofstream out(fs::path(staged.Path()) / ("plane_" + std::to_string(k) + ".jpg"), std::ios::binary);
        out.write(reinterpret_cast<const char*>(jpg.data()), std::streamsize(jpg.size()));
        if (!out)
            throw Error(dir + ": cannot write plane_" + std::to_string(k) + ".jpg (disk full?)");
    }
    nlohmann::json j;
    j["width"] = info.width;
    j["height"] = info.height;
    j["format"] = "jpg";
    j["type"] = "hsh";
    j["colorspace"] = "rgb";
    j["nplanes"] = nplanes;
    j["quality"] = info.jpeg_quality;
    std::vector<double> lights;
    for (const Vec3& l : info.lights)
        for (double v : {l.x, l.y, l.z})
            lights.push_back(std::round(v * 1000) / 1000);
    j["lights"] = lights;
    nlohmann::json material;
    material["scale"] = scale;
    material["bias"] = bias;
    j["materials"] = nlohmann::json::array({material});
    std::ofstream out(fs::path(staged.Path()) / "info.json");
    out << j.dump(1) << "\n";
    out.close();
    if (!out)
        throw Error(dir + ": cannot write info.json (disk full?)");
    staged.Commit();
    return q;
}


}  // namespace screenlit
