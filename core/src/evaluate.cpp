// SPDX-License-Identifier: MIT
#include "screenlit/evaluate.h"

#include <cmath>
#include <limits>

#include "screenlit/error.h"

namespace screenlit {

double ZenithBin::Rmse() const {
    return values ? std::sqrt(sq / double(values)) : std::numeric_limits<double>::quiet_NaN();
}

std::vector<ZenithBin> DecadeBins() {
    std::vector<ZenithBin> b;
    for (int z = 0; z < 90; z += 10)
        b.push_back({double(z), double(z + 10)});
    return b;
}

std::vector<ZenithBin> SplitBins(double split) {
    std::vector<double> edges{split};
    for (double e = split - 10; e > 0; e -= 10)
        edges.insert(edges.begin(), e);
    if (edges.front() < 10 && edges.size() > 1)
        edges.erase(edges.begin());  // the leftover below joins the first bin
    edges.insert(edges.begin(), 0.0);
    for (double e = split + 10; e < 90; e += 10)
        edges.push_back(e);
    if (90 - edges.back() < 10 && edges.back() > split)
        edges.pop_back();  // the leftover above joins the last bin
    edges.push_back(90.0);
    std::vector<ZenithBin> b;
    for (size_t i = 0; i + 1 < edges.size(); ++i)
        if (edges[i + 1] > edges[i])
            b.push_back({edges[i], edges[i + 1]});
    return b;
}

double EvaluateRelit(RexrReader& rexr, const LightSet& test, RelightMode mode, InputEncoding enc,
                     std::vector<ZenithBin>& bins, const ProgressFn& progress, const PixelDecode* decode) {
    const RexrHeader& h = rexr.Header();
    std::vector<std::string> files;
    for (const LightSample& l : test.lights)
        files.push_back(test.Resolve(l.file));
    PhotoStack photos(files, enc, decode);
    if (photos.Width() != h.width || photos.Height() != h.height)
        throw Error(files[0] + ": size " + std::to_string(photos.Width()) + "x" + std::to_string(photos.Height()) +
                    " differs from the relightable image's " + std::to_string(h.width) + "x" +
                    std::to_string(h.height));
    std::vector<float> black;
    if (!test.black_frame.empty()) {  // a capture.json's black frame is subtracted, as in fit
        PhotoStack bs({test.Resolve(test.black_frame)}, enc, decode);  // decoded as the shots are
        if (bs.Width() != h.width || bs.Height() != h.height)
            throw Error(test.Resolve(test.black_frame) + ": black frame size differs from the photos'");
        black.resize(size_t(h.width) * h.height * 3);
        bs.ReadRows(0, 0, h.height, black.data());
    }
    std::vector<float> photo(size_t(h.width) * h.height * 3);
    double total = 0;
    size_t values = 0;
    for (size_t i = 0; i < test.lights.size(); ++i) {
        const LightSample& l = test.lights[i];
        const Image rel = RelightFile(rexr, l.direction, mode);
        photos.ReadRows(i, 0, h.height, photo.data());
        const float inv = float(1.0 / l.intensity);
        double sq = 0;
        for (size_t k = 0; k < photo.size(); ++k) {
            const double d = 255.0 * (double(rel.pixels[k]) - (photo[k] - (black.empty() ? 0.0f : black[k])) * inv);
            sq += d * d;
        }
        const double z = ZenithDeg(l.direction);
        for (ZenithBin& b : bins)
            if (z >= b.lo && (z < b.hi || (b.hi >= 90.0 && z <= 90.0))) {
                b.sq += sq;
                b.values += photo.size();
                b.lights += 1;
                break;
            }
        total += sq;
        values += photo.size();
        if (progress)
            progress(i + 1, test.lights.size());
    }
    return std::sqrt(total / double(values));
}

}  // namespace screenlit
