// SPDX-License-Identifier: MIT
#include "screenlit/graycard.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "screenlit/error.h"
#include "screenlit/light_field.h"

namespace screenlit {

namespace {

void CheckRoi(const std::string& image, const int roi[4], int W, int H) {
    const int x = roi[0], y = roi[1], w = roi[2], h = roi[3];
    if (w < 1 || h < 1 || x < 0 || y < 0 || int64_t(x) + w > W || int64_t(y) + h > H)
        throw Error(image + ": ROI " + std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(w) + "," +
                    std::to_string(h) + " is not inside the " + std::to_string(W) + "x" + std::to_string(H) + " image");
}

}  // namespace

GrayCardCalibration MeasureGrayCard(const std::string& image, const int roi[4], double reflectance, InputEncoding enc,
                                    const std::string& black, double expected) {
    if (!(reflectance > 0.0 && reflectance <= 1.0))
        throw Error("--reflectance: " + std::to_string(reflectance) + " is outside (0, 1]");
    if (!(expected > 0.0) || !std::isfinite(expected))
        throw Error(image + ": the card receives no light in this photo (expected level " + std::to_string(expected) +
                    ")");
    std::vector<std::string> files{image};
    if (!black.empty())
        files.push_back(black);
    PhotoStack stack(files, enc);
    const int W = stack.Width(), H = stack.Height();
    CheckRoi(image, roi, W, H);
    const int x = roi[0], y = roi[1], w = roi[2], h = roi[3];
    GrayCardCalibration cal;
    cal.reflectance = reflectance;
    cal.source_image = image;
    cal.black_image = black;
    cal.expected = expected;
    cal.source_colorspace = stack.EncodingName(0);
    std::copy(roi, roi + 4, cal.roi);
    // The linear value of full scale for the built-in decodes is 1 (integer files).
    const float clip = 0.99f;
    std::vector<float> rows(size_t(W) * h * 3);
    stack.ReadRows(0, y, h, rows.data());
    std::vector<float> black_rows;
    if (!black.empty()) {
        black_rows.resize(rows.size());
        stack.ReadRows(1, y, h, black_rows.data());
    }
    std::vector<float> px;  // kept pixels, interleaved
    size_t clipped = 0;
    for (int r = 0; r < h; ++r)
        for (int c = x; c < x + w; ++c) {
            const float* p = &rows[(size_t(r) * W + c) * 3];
            if (std::max({p[0], p[1], p[2]}) >= clip) {
                ++clipped;
                continue;
            }
            if (black_rows.empty()) {
                px.insert(px.end(), p, p + 3);
            } else {
                const float* b = &black_rows[(size_t(r) * W + c) * 3];
                for (int k = 0; k < 3; ++k)
                    px.push_back(p[k] - b[k]);
            }
        }
    const size_t total = size_t(w) * h;
    if (clipped * 2 > total)
        throw Error(image + ": the gray card is clipped (" + std::to_string(clipped) + " of " + std::to_string(total) +
                    " pixels at full scale): expose darker");
    size_t n = px.size() / 3;
    double med[3], sig[3];
    for (int c = 0; c < 3; ++c) {
        std::vector<float> v(n);
        for (size_t i = 0; i < n; ++i)
            v[i] = px[i * 3 + c];
        std::nth_element(v.begin(), v.begin() + long(n / 2), v.end());
        med[c] = v[n / 2];
        for (float& e : v)
            e = std::fabs(e - float(med[c]));
        std::nth_element(v.begin(), v.begin() + long(n / 2), v.end());
        // Floor: 8-bit steps make the MAD of a smooth card tiny or zero.
        sig[c] = std::max(1.4826 * v[n / 2], 0.02 * std::fabs(med[c]) + 1e-4);
    }
    if (std::max({med[0], med[1], med[2]}) < 0.002)
        throw Error(image + ": the gray card is black in the ROI (linear median " + std::to_string(med[1]) +
                    "): is the ROI on the card, and the card lit?");
    double sum[3] = {0, 0, 0};
    size_t used = 0;
    for (size_t i = 0; i < n; ++i) {
        bool ok = true;
        for (int c = 0; c < 3; ++c)
            ok = ok && std::fabs(px[i * 3 + c] - med[c]) <= 3.5 * sig[c];
        if (!ok)
            continue;
        for (int c = 0; c < 3; ++c)
            sum[c] += px[i * 3 + c];
        ++used;
    }
    cal.pixels_used = used;
    cal.pixels_rejected = total - used;
    for (int c = 0; c < 3; ++c) {
        cal.card_mean[c] = sum[c] / double(used);
        if (!(cal.card_mean[c] > 1e-6))
            throw Error(image + ": the gray card has no signal in channel " + std::string(1, "RGB"[c]));
        cal.gains[c] = reflectance * expected / cal.card_mean[c];
    }
    cal.non_neutral = std::max({cal.gains[0], cal.gains[1], cal.gains[2]}) >
                      3.0 * std::min({cal.gains[0], cal.gains[1], cal.gains[2]});
    return cal;
}

GrayCardCalibration MeasureGrayCardInCapture(const LightSet& set, const int roi[4], double reflectance,
                                             InputEncoding enc) {
    if (set.lights.empty())
        throw Error(set.source + ": no shots");
    const size_t N = set.lights.size();
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    PhotoStack photos(files, enc);  // also checks that every shot opens and shares one size
    const int W = photos.Width(), H = photos.Height();
    CheckRoi(files[0], roi, W, H);
    // The light each shot sends to the card's centre, in the units the fit divides the
    // photos into (the declared intensity): near-field direction and fall-off included. The
    // card lies on the table, below or above the object point by an unknown height: it is
    // found from the photos themselves — the card's brightness in shot i, divided by the
    // light n·v_i(z) its centre would receive at height z, is the same for every shot only at
    // the right z (a 1-D search over -300..+100 mm).
    const double cx = roi[0] + 0.5 * roi[2], cy = roi[1] + 0.5 * roi[3];
    double z_card = 0.0;
    if (set.geometry && N >= 3) {
        std::vector<float> rows(size_t(W) * roi[3] * 3), black_rows;
        if (!set.black_frame.empty()) {
            PhotoStack b({set.Resolve(set.black_frame)}, enc);
            black_rows.resize(rows.size());
            b.ReadRows(0, roi[1], roi[3], black_rows.data());
        }
        std::vector<double> m(N);
        for (size_t i = 0; i < N; ++i) {
            photos.ReadRows(i, roi[1], roi[3], rows.data());
            double sum = 0.0;
            for (int r = 0; r < roi[3]; ++r)
                for (int c = roi[0]; c < roi[0] + roi[2]; ++c)
                    for (int k = 0; k < 3; ++k) {
                        const size_t at = (size_t(r) * W + c) * 3 + k;
                        sum += rows[at] - (black_rows.empty() ? 0.0f : black_rows[at]);
                    }
            m[i] = sum / (double(roi[2]) * roi[3] * 3) / set.lights[i].intensity;
        }
        double best_cv = 1e300;
        for (double z = -300.0; z <= 100.0; z += 0.25) {
            const Vec3 p = PixelToObject(set.geometry->config.camera, W, H, cx, cy, z);
            double s1 = 0.0, s2 = 0.0;
            size_t k = 0;
            for (size_t i = 0; i < N; ++i) {
                const double e = LightVectorAt(set, i, p).z;
                if (!(e > 0.05) || !(m[i] > 0.0))
                    continue;
                const double r = m[i] / e;
                s1 += r;
                s2 += r * r;
                ++k;
            }
            if (k < 3)
                continue;
            const double mean = s1 / double(k), var = std::max(0.0, s2 / double(k) - mean * mean);
            const double cv = std::sqrt(var) / mean;
            if (cv < best_cv) {
                best_cv = cv;
                z_card = z;
            }
        }
    }
    // Without geometry LightVectorAt is the declared direction.
    const Vec3 card = set.geometry ? PixelToObject(set.geometry->config.camera, W, H, cx, cy, z_card) : Vec3();
    std::vector<Vec3> v(N);
    for (size_t i = 0; i < N; ++i)
        v[i] = LightVectorAt(set, i, card);
    size_t best = 0;
    for (size_t i = 1; i < v.size(); ++i)
        if (v[i].z * set.lights[i].intensity > v[best].z * set.lights[best].intensity)
            best = i;
    const double expected = v[best].z * set.lights[best].intensity;  // a flat card: n = +z
    GrayCardCalibration cal = MeasureGrayCard(set.Resolve(set.lights[best].file), roi, reflectance, enc,
                                              set.black_frame.empty() ? "" : set.Resolve(set.black_frame), expected);
    cal.card_height_mm = z_card;
    return cal;
}

}  // namespace screenlit
