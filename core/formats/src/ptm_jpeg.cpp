// SPDX-License-Identifier: MIT
// JPEG-compressed PTM planes (PTM_FORMAT_JPEG_LRGB / _RGB): the prediction rule the reader
// and the encoder share, and the encoder (docs/format.md, ../shared/reference/ptm-jpeg.md).
#include "screenlit/ptm_jpeg.h"

#include <algorithm>
#include <cstdlib>

#include "jpeg_codec.h"
#include "screenlit/error.h"

namespace screenlit {

void PredictPtmPlane(std::vector<uint8_t>& plane, const std::vector<uint8_t>& ref, int transform) {
    // In bytes, mod 256 (the self-consistent reading: the encoder's overflow records repair
    // any pixel whose JPEG error carried the sum across the wrap).
    if (transform == 0)
        for (size_t q = 0; q < plane.size(); ++q)
            plane[q] = uint8_t(plane[q] + ref[q] - 128);
    else
        for (size_t q = 0; q < plane.size(); ++q)
            plane[q] = uint8_t(plane[q] + (255 - ref[q]) - 128);
}

void CheckPtmJpegPlan(const PtmJpegPlan& plan, int n, const std::string& what) {
    if (plan.order.size() != size_t(n) || plan.reference.size() != size_t(n) || plan.transform.size() != size_t(n))
        throw Error(what + ": a JPEG PTM plan needs " + std::to_string(n) + " entries in each array");
    std::vector<bool> seen(size_t(n), false);
    for (int p = 0; p < n; ++p) {
        const int s = plan.order[size_t(p)];
        if (s < 0 || s >= n || seen[size_t(s)])
            throw Error(what + ": the JPEG plane order is not a permutation of 0.." + std::to_string(n - 1));
        seen[size_t(s)] = true;
        const int t = plan.transform[size_t(p)];
        if (t != 0 && t != 1)
            throw Error(what + ": JPEG plane " + std::to_string(p) + ": transform " + std::to_string(t) +
                        " (0 and 1 are written)");
    }
    for (int p = 0; p < n; ++p) {
        const int r = plan.reference[size_t(p)];
        if (r < -1 || r >= n || (r >= 0 && plan.order[size_t(r)] >= plan.order[size_t(p)]))
            throw Error(what + ": JPEG plane " + std::to_string(p) + " refers to plane " + std::to_string(r) +
                        ", which is not decoded before it");
    }
}

namespace {

// What coding `target` costs with a prediction, estimated on a sample of pixels: the variance
// of what would be stored (the JPEG's content), every pixel pushed across the byte range by the
// prediction counted as a full-range jump (it becomes an edge JPEG cannot follow), and so is
// every pixel within 2 levels of 0 or 255: predicted, JPEG's error there wraps the sum round
// and costs an overflow record (a colour plane is 255 wherever that channel is the brightest).
double StoredVariance(const std::vector<uint8_t>& target, const std::vector<uint8_t>* ref, int transform,
                      size_t stride) {
    double s = 0.0, ss = 0.0;
    size_t n = 0, wrapped = 0;
    for (size_t q = 0; q < target.size(); q += stride, ++n) {
        int d = target[q];
        if (ref) {
            d = d - (transform == 0 ? int((*ref)[q]) : 255 - int((*ref)[q])) + 128;
            if (d < 0 || d > 255 || target[q] <= 2 || target[q] >= 253)
                ++wrapped;
        }
        s += d;
        ss += double(d) * d;
    }
    const double mean = s / double(n);
    return ss / double(n) - mean * mean + double(wrapped) / double(n) * 255.0 * 255.0;
}

}  // namespace

PtmJpegCoded EncodePtmJpegPlanes(const std::vector<std::vector<uint8_t>>& planes, int W, int H, int quality,
                                 int max_error, const PtmJpegPlan* fixed) {
    const int n = int(planes.size());
    const size_t WH = size_t(W) * size_t(H);
    if ((n != 9 && n != 18) || W < 1 || H < 1 || WH >= (uint64_t(1) << 32))
        throw Error("internal error: a JPEG PTM has 9 or 18 planes of fewer than 2^32 pixels");
    for (const auto& p : planes)
        if (p.size() != WH)
            throw Error("internal error: a JPEG PTM plane of the wrong size");
    if (quality < 1 || quality > 100)
        throw Error("JPEG quality " + std::to_string(quality) + ": outside 1..100");
    if (max_error < 0 || max_error > 255)
        throw Error("JPEG PTM overflow tolerance " + std::to_string(max_error) + ": outside 0..255");
    PtmJpegCoded out;
    out.plan.order.assign(size_t(n), -1);
    out.plan.reference.assign(size_t(n), -1);
    out.plan.transform.assign(size_t(n), 0);
    if (fixed) {
        CheckPtmJpegPlan(*fixed, n, "JPEG PTM");
        out.plan = *fixed;
    }
    out.decoded.assign(size_t(n), {});
    std::vector<std::vector<uint8_t>> stream(static_cast<size_t>(n)), records(static_cast<size_t>(n));
    const size_t stride = std::max<size_t>(1, WH / 65536);
    std::vector<int> by_step(size_t(n), -1);
    if (fixed)
        for (int p = 0; p < n; ++p)
            by_step[size_t(fixed->order[size_t(p)])] = p;
    std::vector<bool> done(size_t(n), false);
    std::vector<double> own(static_cast<size_t>(n));  // each plane's variance coded alone
    for (int c = 0; c < n && !fixed; ++c)
        own[size_t(c)] = std::max(1.0, StoredVariance(planes[size_t(c)], nullptr, 0, stride));
    for (int step = 0; step < n; ++step) {
        int p = by_step[size_t(step)];
        if (!fixed) {
            // Greedy: the plane whose best prediction from a decoded plane (direct or inverted)
            // stores the least variance relative to its own, when that is under half; else the
            // first plane not yet coded, coded alone.
            double best_ratio = 0.5;
            int best_r = -1, best_t = 0;
            for (int c = 0; c < n; ++c) {
                if (done[size_t(c)])
                    continue;
                for (int r = 0; r < n; ++r)
                    for (int t = 0; t < 2 && done[size_t(r)]; ++t) {
                        const double ratio =
                            StoredVariance(planes[size_t(c)], &out.decoded[size_t(r)], t, stride) / own[size_t(c)];
                        if (ratio < best_ratio) {
                            best_ratio = ratio;
                            p = c;
                            best_r = r;
                            best_t = t;
                        }
                    }
            }
            if (p < 0)
                for (int c = 0; c < n && p < 0; ++c)
                    if (!done[size_t(c)])
                        p = c;
            out.plan.reference[size_t(p)] = best_r;
            out.plan.transform[size_t(p)] = best_t;
            out.plan.order[size_t(p)] = step;
        }
        const std::vector<uint8_t>& target = planes[size_t(p)];
        const int r = out.plan.reference[size_t(p)], t = out.plan.transform[size_t(p)];
        std::vector<uint8_t> stored(target);
        if (r >= 0) {
            const std::vector<uint8_t>& ref = out.decoded[size_t(r)];
            for (size_t q = 0; q < WH; ++q)
                stored[q] = uint8_t(target[q] - (t == 0 ? int(ref[q]) : 255 - int(ref[q])) + 128);
        }
        stream[size_t(p)] = EncodeJpeg(stored.data(), W, H, 1, quality);
        // The plane as the reader rebuilds it (the same libjpeg, the same rule), then the
        // pixels it gets wrong by more than max_error levels repaired by overflow records.
        std::vector<uint8_t> rec = DecodeJpeg(stream[size_t(p)].data(), stream[size_t(p)].size(), W, H, 1, "JPEG PTM");
        if (r >= 0)
            PredictPtmPlane(rec, out.decoded[size_t(r)], t);
        for (size_t q = 0; q < WH; ++q)
            if (std::abs(int(rec[q]) - int(target[q])) > max_error) {
                const uint8_t e[5] = {uint8_t(q >> 24), uint8_t(q >> 16), uint8_t(q >> 8), uint8_t(q), target[q]};
                records[size_t(p)].insert(records[size_t(p)].end(), e, e + 5);
                rec[q] = target[q];
            }
        out.overflow_records += records[size_t(p)].size() / 5;
        out.decoded[size_t(p)] = std::move(rec);
        done[size_t(p)] = true;
    }
    auto line = [&](auto get) {
        std::string s;
        for (int p = 0; p < n; ++p)
            s += (p ? " " : "") + std::to_string(get(p));
        return s + "\n";
    };
    out.header = std::to_string(quality) + "\n";
    out.header += line([&](int p) { return out.plan.transform[size_t(p)]; });
    out.header += line([](int) { return 0; });
    out.header += line([](int) { return 0; });
    out.header += line([&](int p) { return out.plan.order[size_t(p)]; });
    out.header += line([&](int p) { return out.plan.reference[size_t(p)]; });
    out.header += line([&](int p) { return stream[size_t(p)].size(); });
    out.header += line([&](int p) { return records[size_t(p)].size() / 5; });
    for (int p = 0; p < n; ++p) {
        out.body.insert(out.body.end(), stream[size_t(p)].begin(), stream[size_t(p)].end());
        out.body.insert(out.body.end(), records[size_t(p)].begin(), records[size_t(p)].end());
    }
    return out;
}

}  // namespace screenlit
