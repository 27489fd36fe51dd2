// SPDX-License-Identifier: MIT
#include "screenlit/evaluate.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <limits>

#include "screenlit/error.h"
#include "screenlit/render.h"
#include "screenlit/horizon.h"
#include "screenlit/hsh.h"
#include "screenlit/light_field.h"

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

namespace {

// The relit image under test light `i` as each pixel received it: the light field's node
// vectors v = k·d blended bilinearly, exactly the fit's forward model — the HSH part
// Σ_q w_q k_q H(d_q)·c, the Lambert part ρ·max(0, n·v) — and the blend weight α of the
// declared direction.
Image RelightNearField(RelightableReader& reader, const LightField& field, const LightSet& test, size_t i, RelightMode mode) {
    const RexrHeader& h = reader.Header();
    const int T = h.Terms(), nodes = field.NodesX() * field.NodesY();
    if (mode == RelightMode::Normal || mode == RelightMode::Albedo || mode == RelightMode::Height)
        return RelightFile(reader, test.lights[i].direction, mode);
    std::vector<double> nb(size_t(nodes) * T);  // k·H(d) per node
    std::vector<Vec3> nv(static_cast<size_t>(nodes));
    for (int q = 0; q < nodes; ++q) {
        const Vec3 v = field.Node(q % field.NodesX(), q / field.NodesX())[i];
        nv[size_t(q)] = v;
        ModelBasis(h, Normalize(v), &nb[size_t(q) * T]);
        for (int k = 0; k < T; ++k)
            nb[size_t(q) * T + k] *= Length(v);
    }
    const double alpha = mode == RelightMode::Lambert || mode == RelightMode::Brdf ? 1.0
                         : mode == RelightMode::Hsh                                  ? 0.0
                                                                                     : BlendAlpha(h, test.lights[i].direction);
    const bool lobes = ModeAddsLobe(h, mode);
    Image img(h.width, h.height, 3);
    RexrBand band;
    std::vector<double> w(static_cast<size_t>(T));
    for (int y0 = 0; y0 < h.height; y0 += 64) {
        const int rows = std::min(64, h.height - y0);
        reader.ReadBand(y0, rows, band,
                        kPartAll | (alpha > 0.0 || lobes ? kPartHorizon : 0u) | (lobes ? kPartReflectance : 0u));
        const size_t px = band.Pixels();
        for (int r = 0; r < rows; ++r)
            for (int x = 0; x < h.width; ++x) {
                int idx[4];
                double wt[4];
                field.Weights(x + 0.5, y0 + r + 0.5, idx, wt);
                std::fill(w.begin(), w.end(), 0.0);
                Vec3 v;
                for (int q = 0; q < 4; ++q) {
                    if (wt[q] == 0.0)
                        continue;
                    for (int k = 0; k < T; ++k)
                        w[size_t(k)] += wt[q] * nb[size_t(idx[q]) * T + k];
                    v += nv[size_t(idx[q])] * wt[q];
                }
                const size_t p = size_t(r) * h.width + x;
                const Vec3 n(band.normal[p], band.normal[px + p], band.normal[2 * px + p]);
                double ndl = std::max(0.0, Dot(n, v)), vis = 1.0;
                if (band.azimuths > 0)  // cast shadows, for the direction this pixel receives
                    vis = ShadowVisibility(LookupShadow(v, band.azimuths, h.shadow_softness_deg), &band.horizon[p], px);
                RelitPixel(band, p, w.data(), ndl * vis, alpha, 1.0f, &img.at(x, y0 + r, 0));
                if (lobes)  // the lobe as the fit subtracted it: k·lobe(d) for the vector k·d
                    AddLobe(band, p, Normalize(v), Length(v) * vis, &img.at(x, y0 + r, 0));
            }
    }
    return img;
}

}  // namespace

double EvaluateRelit(RelightableReader& rexr, const LightSet& test, RelightMode mode, InputEncoding enc,
                     std::vector<ZenithBin>& bins, const ProgressFn& progress, const PixelDecode* decode,
                     EvalOptions* eval) {
    const bool censor = !eval || eval->censor;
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
    // A capture.json with its geometry: the photos were lit by near patches, so each pixel is
    // relit under the light it received (the same light field the fit uses).
    std::unique_ptr<LightField> field;
    if (test.geometry)  // on the surface the fit estimated, when it did
        field = std::make_unique<LightField>(
            test, h.width, h.height, 17, 13,
            HeightGridFunction(h.height_grid_mm, h.height_grid_w, h.height_grid_h, h.width, h.height));
    double total = 0;
    size_t values = 0;
    for (size_t i = 0; i < test.lights.size(); ++i) {
        const LightSample& l = test.lights[i];
        const Image rel = field && field->NearField() ? RelightNearField(rexr, *field, test, i, mode)
                                                      : RelightFile(rexr, l.direction, mode);
        photos.ReadRows(i, 0, h.height, photo.data());
        const float inv = float(1.0 / l.intensity), clip = photos.ClipLevel(i);
        double sq = 0;
        size_t clipped = 0;
        for (size_t k = 0; k < photo.size(); ++k) {
            double d = 255.0 * (double(rel.pixels[k]) - (photo[k] - (black.empty() ? 0.0f : black[k])) * inv);
            if (photo[k] >= clip) {  // the camera recorded "at least this"
                ++clipped;
                if (censor && d > 0.0)
                    d = 0.0;
            }
            sq += d * d;
        }
        if (eval) {
            eval->clipped += clipped;
            eval->values += photo.size();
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
