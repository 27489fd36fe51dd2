// SPDX-License-Identifier: MIT
// screenlit — light directions from glossy spheres in the photos (sphere_lights.h,
// docs/lights.md).
//
//  1. One pass over the stack: the per-pixel maximum M and mean A of the luminance.
//  2. Spheres (auto): pixels bright in one photo and dark on average ((M − A)/A large) are
//     highlights; clustered, each cluster is the trail of one sphere's highlight. The circle
//     around it is searched on M (the table around a sphere is lit in some photo, the sphere's
//     rim in none), then fitted sub-pixel to edge points found along rays (robust circle fit;
//     in a pinhole camera a cone of rays, whose image is an ellipse).
//  3. A second pass reads each sphere's crop from every photo. What does not move (a chrome
//     ball's reflections of the camera, a lamp, the room) is the per-pixel median; the light's
//     highlight is the compact blob above it, at half its peak. Its centre is the mean normal
//     of the blob per solid angle: exact for any lobe symmetric about the half vector,
//     clipped or not (an image-space centroid is biased towards the sphere's centre by
//     foreshortening, ~0.4° for a clipped highlight at 40°).
//  4. The direction is the mirror reflection of the view ray at that normal.
#include "screenlit/sphere_lights.h"

#include "sphere_find.h"

#include "parallel.h"
#include "raster.h"

#include <Eigen/Dense>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <cstdio>
#include <mutex>
#include <numeric>

#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"



namespace screenlit {

using namespace spheres;

namespace {

// Each sphere's crop: its luminance in every photo.
struct Crop {
    int x0, y0, w, h;
    std::vector<float> y;  // N × h × w
};

// One run of EstimateLights, stage by stage (the numbered steps at the top of this file).
class LightsRun {
public:
    LightsRun(const std::vector<std::string>& photos_, const SphereLightsOptions& opt_, const ProgressFn& progress_)
        : photos(photos_), opt(opt_), progress(progress_), stack(photos_, opt_.encoding, opt_.decode),
          W(stack.Width()), H(stack.Height()), N(stack.Count()), cam{W, H, 0.0}, total(2 * N) {
        if (opt.focal_mm > 0.0 && opt.sensor_mm > 0.0)
            cam.F = opt.focal_mm * W / opt.sensor_mm;
        res.width = W;
        res.height = H;
    }
    SphereLightsResult Run() {
        MaxAndMean();
        FindSpheres();
        ReadCrops();
        FindHighlights();
        if (opt.spheres.empty())
            DropFalseSpheres();
        Scale();
        Directions();
        if (roi)
            Intensities();
        res.spheres = spheres;
        return res;
    }

private:
    void Tick() {
        const size_t d = ++done;
        if (progress)
            progress(d, total);
    }
    void MaxAndMean();
    void FindSpheres();
    void ReadCrops();
    void FindHighlights();
    void HighlightsOf(size_t si, float clip);
    void OneHighlight(size_t si, size_t i, const std::vector<DiskPx>& disk, const std::vector<int>& where,
                      const std::vector<float>& med, float clip, double& peak_out);
    void DropFalseSpheres();
    void Scale();
    void Directions();
    void PlaceOnDome(const std::vector<std::pair<size_t, size_t>>& singles);
    void Triangulate(size_t i, const std::vector<size_t>& ok);
    void Intensities();

    const std::vector<std::string>& photos;
    const SphereLightsOptions& opt;
    const ProgressFn& progress;
    PhotoStack stack;
    const int W, H;
    const size_t N;
    Camera cam;
    SphereLightsResult res;
    std::atomic<size_t> done{0};
    const size_t total;
    Gray M, A;                        // 1: the luminance's maximum and mean
    std::vector<SphereFit> spheres;   // 2
    std::vector<std::string> rejected;
    std::vector<Crop> crops;          // 3
    bool roi = false;
    std::vector<double> roi_mean;
    double R = 0.0;                   // 5: the spheres' radius (mm), 0 = unknown
};

// 1. The maximum and the mean of the luminance.
void LightsRun::MaxAndMean() {
    M = Gray{W, H, std::vector<float>(size_t(W) * H, 0.0f)};
    A = Gray{W, H, std::vector<float>(size_t(W) * H, 0.0f)};
    {
        std::mutex mu;
        const int band = 128;
        ParallelFor(0, int64_t(N), [&](int64_t i) {
            std::vector<float> buf;
            std::vector<float> y;
            for (int y0 = 0; y0 < H; y0 += band) {
                const int rows = std::min(band, H - y0);
                buf.resize(size_t(rows) * W * 3);
                stack.ReadRows(size_t(i), y0, rows, buf.data());
                y.resize(size_t(rows) * W);
                for (size_t k = 0; k < y.size(); ++k)
                    y[k] = Luma(&buf[k * 3]);
                std::lock_guard<std::mutex> lock(mu);
                float* m = &M.v[size_t(y0) * W];
                float* a = &A.v[size_t(y0) * W];
                for (size_t k = 0; k < y.size(); ++k) {
                    m[k] = std::max(m[k], y[k]);
                    a[k] += y[k] / float(N);
                }
            }
            Tick();
        });
    }
}

// 2. The spheres.
void LightsRun::FindSpheres() {
    if (!opt.spheres.empty()) {
        const Gray S = opt.exact ? Gray() : StaticImage(M, A, N);
        for (const SphereCircle& c : opt.spheres) {
            if (!(c.r >= 4.0))
                throw Error(Fmt("--sphere %.1f,%.1f,%.1f: the radius must be at least 4 pixels", c.x, c.y, c.r));
            SphereFit s;
            s.circle = c;
            if (!opt.exact) {
                // A circle drawn around the ball and its mount's ring (or loosely): the ball
                // inside it, as the trail search finds it, where the highlights say so.
                SphereCircle guess = c, ball;
                const std::vector<Pt> trail = TrailInside(M, A, N, c);
                const double step = std::max(1.0, c.r / 40.0);
                int polarity = 0;
                if (!(trail.size() >= 3 &&
                      BallCircle(S, trail, c.x - 0.3 * c.r, c.x + 0.3 * c.r, c.y - 0.3 * c.r, c.y + 0.3 * c.r,
                                 std::max(5.0, 0.25 * c.r), 1.1 * c.r, step, ball, polarity) > 0.0))
                    polarity = 0;  // no highlights inside it: the circle as given, either polarity
                else
                    guess = ball;
                s = RefineSphere(S, cam, guess, std::max(2.0, 0.15 * guess.r), polarity);
            }
            else if (cam.Persp()) {
                s.axis = cam.Ray(c.x, c.y);
                s.sin_half = std::sin(std::atan(c.r / cam.F));
            }
            spheres.push_back(s);
        }
    } else {
        if (N < 4)
            throw Error("lights: finding the spheres needs at least 4 photos (" + std::to_string(N) +
                        " given); give the circle with --sphere x,y,r");
        const Gray S = StaticImage(M, A, N);
        for (const Candidate& c : FindTrails(M, A, S, N)) {
            SphereFit s = RefineSphere(S, cam, c.guess, 2.0 * c.search, c.polarity);
            const double tol = std::max(1.0, 0.03 * s.circle.r);
            if (s.edge_points < 32 || s.edge_rms_px > tol || s.circle.r < 8.0) {
                // (Under 8 px a "circle" is the edge of a highlight itself, and a sphere that
                // small would give directions no better than a few degrees.)
                rejected.push_back(Fmt("(%.0f, %.0f)", c.guess.x, c.guess.y) + ": no round silhouette around its highlights");
                continue;
            }
            // Two trails on one sphere (two monitors flanking the camera light its two sides):
            // the same circle twice; the better fit stays.
            bool same = false;
            for (SphereFit& o : spheres)
                if (std::hypot(o.circle.x - s.circle.x, o.circle.y - s.circle.y) < 0.5 * std::min(o.circle.r, s.circle.r) &&
                    std::abs(o.circle.r - s.circle.r) < 0.2 * std::max(o.circle.r, s.circle.r)) {
                    same = true;
                    if (s.edge_rms_px < o.edge_rms_px)
                        o = s;
                }
            if (!same)
                spheres.push_back(s);
        }
        if (spheres.empty())
            throw Error(photos[0] + " (and the other " + std::to_string(N - 1) +
                        " photos): no sphere found — looked for compact highlights that move from photo to photo inside "
                        "a round silhouette" +
                        (rejected.empty() ? std::string(" and found no moving highlight")
                                          : "; rejected " + rejected[0]) +
                        "; give it with --sphere x,y,r (pixels)");
    }
    for (const SphereFit& s : spheres) {
        const SphereCircle& c = s.circle;
        if (c.x - c.r < 1.0 || c.y - c.r < 1.0 || c.x + c.r > W - 1.0 || c.y + c.r > H - 1.0)
            throw Error(photos[0] + Fmt(": the sphere at (%.1f, %.1f) of radius %.1f px", c.x, c.y, c.r) +
                        " crosses the image edge (" + std::to_string(W) + "x" + std::to_string(H) +
                        "): its rim cannot be fitted; frame the sphere whole");
        if (!opt.exact && !opt.spheres.empty() && (s.edge_points < 16 || s.edge_rms_px > std::max(1.5, 0.05 * c.r)))
            throw Error(photos[0] + Fmt(": no round silhouette near the --sphere circle (%.1f, %.1f, r %.1f)", c.x, c.y, c.r) +
                        "; check the circle, or give it as it is with --sphere-exact");
    }
}

// 3. Each sphere's crop from every photo (and the intensity region's mean).
void LightsRun::ReadCrops() {
    int ya = H, yb = 0;
    for (const SphereFit& s : spheres) {
        Crop c;
        c.x0 = std::max(0, int(std::floor(s.circle.x - s.circle.r * 1.02 - 2)));
        c.y0 = std::max(0, int(std::floor(s.circle.y - s.circle.r * 1.02 - 2)));
        const int x1 = std::min(W, int(std::ceil(s.circle.x + s.circle.r * 1.02 + 2)));
        const int y1 = std::min(H, int(std::ceil(s.circle.y + s.circle.r * 1.02 + 2)));
        c.w = x1 - c.x0;
        c.h = y1 - c.y0;
        if (double(c.w) * c.h * N > 3e8)
            throw Error(photos[0] + Fmt(": a sphere of radius %.0f px in %.0f photos is more than this command holds (1.2 GB of crops)", s.circle.r, double(N)));
        c.y.assign(size_t(c.w) * c.h * N, 0.0f);
        ya = std::min(ya, c.y0);
        yb = std::max(yb, y1);
        crops.push_back(std::move(c));
    }
    roi = opt.intensity_roi[2] > 0 && opt.intensity_roi[3] > 0;
    if (roi) {
        const int* r = opt.intensity_roi;
        if (r[0] < 0 || r[1] < 0 || r[0] + r[2] > W || r[1] + r[3] > H)
            throw Error(photos[0] + ": the intensity region leaves the " + std::to_string(W) + "x" + std::to_string(H) + " image");
        ya = std::min(ya, r[1]);
        yb = std::max(yb, r[1] + r[3]);
    }
    roi_mean.assign(N, 0.0);
    ParallelFor(0, int64_t(N), [&](int64_t i) {
        std::vector<float> buf;
        const int band = 128;
        double rsum = 0.0;
        for (int y0 = ya; y0 < yb; y0 += band) {
            const int rows = std::min(band, yb - y0);
            buf.resize(size_t(rows) * W * 3);
            stack.ReadRows(size_t(i), y0, rows, buf.data());
            for (Crop& c : crops)
                for (int y = std::max(y0, c.y0); y < std::min(y0 + rows, c.y0 + c.h); ++y)
                    for (int x = 0; x < c.w; ++x)
                        c.y[(size_t(i) * c.h + (y - c.y0)) * c.w + x] = Luma(&buf[(size_t(y - y0) * W + c.x0 + x) * 3]);
            if (roi) {
                const int* r = opt.intensity_roi;
                for (int y = std::max(y0, r[1]); y < std::min(y0 + rows, r[1] + r[3]); ++y)
                    for (int x = r[0]; x < r[0] + r[2]; ++x)
                        rsum += Luma(&buf[(size_t(y - y0) * W + x) * 3]);
            }
        }
        if (roi)
            roi_mean[size_t(i)] = rsum / (double(opt.intensity_roi[2]) * opt.intensity_roi[3]);
        Tick();
    });
}

// 4. The highlights.
void LightsRun::FindHighlights() {
    const float clip = *std::max_element(M.v.begin(), M.v.end());
    res.highlights.assign(N, std::vector<PhotoHighlight>(spheres.size()));
    for (size_t si = 0; si < spheres.size(); ++si)
        HighlightsOf(si, clip);
}

void LightsRun::HighlightsOf(size_t si, float clip) {
    const SphereFit& s = spheres[si];
    const Crop& c = crops[si];
    // The disk: pixels whose centre is inside the silhouette, with their normal and weight.
    std::vector<DiskPx> disk;
    std::vector<int> where(size_t(c.w) * c.h, -1);
    for (int y = 0; y < c.h; ++y)
        for (int x = 0; x < c.w; ++x) {
            const double px = c.x0 + x + 0.5, py = c.y0 + y + 0.5;
            Vec3 n, v;
            if (!NormalAt(s, cam, px, py, n, v))
                continue;
            // Within 1.5 px of the silhouette: a blob that reaches it is cut off.
            Vec3 n2, v2;
            const double dx = px - s.circle.x, dy = py - s.circle.y, d = std::max(1e-9, std::hypot(dx, dy));
            const bool rim = !NormalAt(s, cam, px + 1.5 * dx / d, py + 1.5 * dy / d, n2, v2);
            where[size_t(y) * c.w + x] = int(disk.size());
            disk.push_back({y * c.w + x, n, v, rim});
        }
    if (disk.size() < 9)
        throw Error(photos[0] + Fmt(": the sphere at (%.1f, %.1f) of radius %.1f px covers too few pixels", s.circle.x, s.circle.y, s.circle.r));
    // What does not move: the second-darkest value per pixel, not the median: a broad
    // highlight (a large monitor patch, a soft lobe) covers a pixel in most photos of a
    // shoot. The second, so that one photo whose light did not fire leaves it as it is.
    std::vector<float> med(disk.size());
    {
        std::vector<float> vals(N);
        const size_t q = N >= 6 ? 1 : 0;
        for (size_t k = 0; k < disk.size(); ++k) {
            for (size_t i = 0; i < N; ++i)
                vals[i] = c.y[i * c.w * c.h + size_t(disk[k].idx)];
            std::nth_element(vals.begin(), vals.begin() + long(q), vals.end());
            med[k] = vals[q];
        }
    }
    std::vector<double> peaks(N, 0.0);
    ParallelFor(0, int64_t(N), [&](int64_t i) { OneHighlight(si, size_t(i), disk, where, med, clip, peaks[size_t(i)]); });
    // A photo whose highlight is a small fraction of the others' is a reflection, not the light.
    const double pm = Median(peaks);
    for (size_t i = 0; i < N; ++i)
        if (res.highlights[i][si].ok && peaks[i] < 0.05 * pm) {
            res.highlights[i][si].ok = false;
            res.highlights[i][si].problem = "no highlight (faint)";
        }
}

// Photo i's highlight on sphere si.
void LightsRun::OneHighlight(size_t si, size_t i, const std::vector<DiskPx>& disk, const std::vector<int>& where,
                             const std::vector<float>& med, float clip, double& peak_out) {
    const SphereFit& s = spheres[si];
    const Crop& c = crops[si];
    PhotoHighlight& hl = res.highlights[i][si];
    const float* img = &c.y[size_t(i) * c.w * c.h];
    std::vector<double> D(disk.size());
    for (size_t k = 0; k < disk.size(); ++k)
        D[k] = double(img[disk[k].idx]) - med[k];
    std::vector<double> absd(D.size());
    for (size_t k = 0; k < D.size(); ++k)
        absd[k] = std::abs(D[k]);
    const double sigma = 1.4826 * Median(absd);
    const size_t pk = size_t(std::max_element(D.begin(), D.end()) - D.begin());
    const double peak = D[pk];
    peak_out = peak;
    if (!(peak > std::max(10.0 * sigma, 0.02))) {
        hl.problem = "no highlight";
        return;
    }
    const double tau = 0.5 * peak;
    // Components above half the peak.
    std::vector<int> comp(disk.size(), -1);
    std::vector<double> comp_peak;
    std::vector<size_t> comp_size, comp_at;
    for (size_t k0 = 0; k0 < disk.size(); ++k0) {
        if (D[k0] <= tau || comp[k0] >= 0)
            continue;
        const int id = int(comp_peak.size());
        comp_peak.push_back(D[k0]);
        comp_size.push_back(0);
        comp_at.push_back(k0);
        comp[k0] = id;
        // Over the crop's grid; where[] maps it to the disk (−1 outside the silhouette).
        std::vector<size_t> stack{size_t(disk[k0].idx)};
        Flood(
            stack, c.w, c.h, true,
            [&](size_t j) {
                const int k = where[j];
                return k >= 0 && comp[size_t(k)] < 0 && D[size_t(k)] > tau ? (comp[size_t(k)] = id, true) : false;
            },
            [&](size_t j) {
                const size_t k = size_t(where[j]);
                ++comp_size[size_t(id)];
                if (D[k] > comp_peak[size_t(id)]) {
                    comp_peak[size_t(id)] = D[k];
                    comp_at[size_t(id)] = k;
                }
            });
    }
    const int main = comp[pk];
    for (size_t id = 0; id < comp_peak.size(); ++id) {
        if (int(id) == main || (comp_size[id] < 2 && comp_peak[id] < 0.8 * peak))
            continue;
        const DiskPx& a = disk[pk];
        const DiskPx& b = disk[comp_at[id]];
        hl.problem = "two highlights, at (" + Fmt("%.0f, %.0f", c.x0 + a.idx % c.w + 0.5, c.y0 + a.idx / c.w + 0.5) +
                     ") and (" + Fmt("%.0f, %.0f", c.x0 + b.idx % c.w + 0.5, c.y0 + b.idx / c.w + 0.5) + ")";
        return;
    }
    // The blob's extent for its centre: grown from the half-peak component down to a
    // fifth of the peak (or 4 sigma), so that the partly lit pixels at its edge, which
    // place a small blob to a fraction of a pixel, count with their values.
    const double tau2 = std::max(0.2 * peak, 4.0 * sigma);
    std::vector<uint8_t> in(disk.size(), 0);
    std::vector<size_t> seeds;
    for (size_t k = 0; k < disk.size(); ++k)
        if (comp[k] == main) {
            in[k] = 1;
            seeds.push_back(size_t(disk[k].idx));
        }
    Flood(seeds, c.w, c.h, true, [&](size_t j) {
        const int k = where[j];
        return k >= 0 && !in[size_t(k)] && D[size_t(k)] > tau2 ? (in[size_t(k)] = 1, true) : false;
    });
    Vec3 acc;
    size_t at_clip = 0;
    bool rim = false;
    for (size_t k = 0; k < disk.size(); ++k) {
        if (!in[k])
            continue;
        rim = rim || disk[k].rim;
        at_clip += img[disk[k].idx] >= 0.995f * clip;
        // Per solid angle of normals: the image area of a pixel is cos(n, v) of it.
        acc += disk[k].n * ((D[k] - tau2) / std::max(0.1, Dot(disk[k].n, disk[k].v)));
    }
    if (rim) {
        hl.problem = "highlight on the rim";
        return;
    }
    hl.normal = Normalize(acc);
    // The view vector at that normal's surface point.
    Vec3 v(0, 0, 1), P;
    if (cam.Persp()) {
        P = s.axis + hl.normal * s.sin_half;
        v = -Normalize(P);
        cam.Project(P, hl.x, hl.y);
    } else {
        hl.x = s.circle.x + hl.normal.x * s.circle.r;
        hl.y = s.circle.y - hl.normal.y * s.circle.r;
    }
    hl.direction = Normalize(MirrorLight(hl.normal, v));
    hl.clipped = at_clip >= 3;
    if (hl.direction.z <= 0.02) {
        hl.problem = "highlight gives a light at or below the horizon";
        return;
    }
    hl.ok = true;
}

// Auto detection: a "sphere" with few good highlights was something else.
void LightsRun::DropFalseSpheres() {
    std::vector<SphereFit> keep;
    std::vector<std::vector<PhotoHighlight>> hk(N);
    for (size_t si = 0; si < spheres.size(); ++si) {
        size_t ok = 0;
        for (size_t i = 0; i < N; ++i)
            ok += res.highlights[i][si].ok;
        if (ok * 2 < N) {
            rejected.push_back(Fmt("(%.0f, %.0f)", spheres[si].circle.x, spheres[si].circle.y) +
                               ": a single clean highlight in " + std::to_string(ok) + " of " + std::to_string(N) + " photos");
            continue;
        }
        keep.push_back(spheres[si]);
        for (size_t i = 0; i < N; ++i)
            hk[i].push_back(res.highlights[i][si]);
    }
    if (keep.empty())
        throw Error(photos[0] + " (and the other " + std::to_string(N - 1) + " photos): no sphere found; rejected " +
                    rejected[0] + "; give it with --sphere x,y,r (pixels)");
    spheres.swap(keep);
    res.highlights.swap(hk);
}

// 5. The object frame's scale and the spheres' centres.
void LightsRun::Scale() {
    R = opt.sphere_diameter_mm / 2.0;
    if (R > 0.0) {
        if (cam.Persp()) {
            double dc = 0.0;
            for (SphereFit& s : spheres) {
                const double dist = R / s.sin_half;
                dc += (-s.axis.z * dist + R) / spheres.size();
            }
            res.camera_distance_mm = dc;
            res.field_width_mm = opt.sensor_mm * dc / opt.focal_mm;
            for (SphereFit& s : spheres)
                s.center_mm = s.axis * (R / s.sin_half) + Vec3(0, 0, dc);
        } else {
            double rp = 0.0;
            for (const SphereFit& s : spheres)
                rp += s.circle.r / spheres.size();
            const double mm = R / rp;
            res.field_width_mm = W * mm;
            for (SphereFit& s : spheres)
                s.center_mm = Vec3((s.circle.x - W / 2.0) * mm, (H / 2.0 - s.circle.y) * mm, R);
        }
    }
}

// 6. Per photo: the direction, the spheres' disagreement, the position.
void LightsRun::Directions() {
    for (const auto& [photo, sphere] : opt.exclude) {
        if (photo >= N || sphere >= int(spheres.size()))
            throw Error(Fmt("--exclude %.0f:%.0f: there are %.0f photos", double(photo + 1), double(sphere + 1), double(N)) +
                        " and " + std::to_string(spheres.size()) + " sphere(s)");
        for (size_t si = 0; si < spheres.size(); ++si)
            if (sphere < 0 || size_t(sphere) == si) {
                res.highlights[photo][si].ok = false;
                res.highlights[photo][si].problem = "excluded (--exclude)";
            }
    }
    res.directions.assign(N, Vec3());
    res.problems.assign(N, "");
    res.disagreement_deg.assign(N, std::nan(""));
    res.positions_mm.assign(N, Vec3());
    res.intensities.assign(N, 1.0);
    std::vector<std::pair<size_t, size_t>> singles;  // {photo, its one sphere}
    const bool want_pos = R > 0.0 && spheres.size() >= 2;
    res.has_positions = want_pos;
    if (R > 0.0 && spheres.size() < 2)
        res.positions_note = "one sphere: positions need two";
    for (size_t i = 0; i < N; ++i) {
        Vec3 sum;
        std::vector<size_t> ok;
        std::string why;
        for (size_t si = 0; si < spheres.size(); ++si) {
            const PhotoHighlight& h = res.highlights[i][si];
            if (h.ok) {
                sum += h.direction;
                ok.push_back(si);
            } else {
                why += (why.empty() ? "" : "; ") + (spheres.size() > 1 ? "sphere " + std::to_string(si + 1) + ": " : "") + h.problem;
            }
        }
        if (ok.empty()) {
            res.problems[i] = why;
            res.has_positions = false;
            continue;
        }
        res.directions[i] = Normalize(sum);
        if (ok.size() >= 2) {
            double worst = 0.0;
            for (size_t a = 0; a < ok.size(); ++a)
                for (size_t b = a + 1; b < ok.size(); ++b)
                    worst = std::max(worst, AngleDeg(res.highlights[i][ok[a]].direction, res.highlights[i][ok[b]].direction));
            res.disagreement_deg[i] = worst;
        }
        if (!want_pos)
            continue;
        if (ok.size() < 2) {
            singles.push_back({i, ok[0]});
            continue;
        }
        Triangulate(i, ok);
    }
    if (res.has_positions && !singles.empty())
        PlaceOnDome(singles);
    if (!res.has_positions)
        res.positions_mm.assign(N, Vec3());
}

// Photos whose highlight is on one sphere only: their light where that sphere's reflected ray
// meets the dome (a sphere) fitted through the triangulated lights, when there are enough of
// them (8) and they lie on one (RMS ≤ 5 % of its radius: the triangulation's own scatter on
// small balls, 4.5 % at 40 px). Else no positions at all, as before.
void LightsRun::PlaceOnDome(const std::vector<std::pair<size_t, size_t>>& singles) {
    std::vector<Vec3> pts;
    for (size_t i = 0; i < N; ++i)
        if (res.problems[i].empty() && !std::isnan(res.disagreement_deg[i]))
            pts.push_back(res.positions_mm[i]);
    // |x|² = 2 c·x + (ρ² − |c|²): linear in c and k = ρ² − |c|².
    Eigen::MatrixXd A(pts.size(), 4);
    Eigen::VectorXd b(pts.size());
    for (size_t k = 0; k < pts.size(); ++k) {
        A.row(Eigen::Index(k)) << 2 * pts[k].x, 2 * pts[k].y, 2 * pts[k].z, 1.0;
        b(Eigen::Index(k)) = Dot(pts[k], pts[k]);
    }
    bool ok = pts.size() >= 8;
    Vec3 c;
    double rho = 0.0, rms = 0.0;
    if (ok) {
        const Eigen::Vector4d x = A.colPivHouseholderQr().solve(b);
        c = Vec3(x[0], x[1], x[2]);
        rho = std::sqrt(std::max(0.0, x[3] + Dot(c, c)));
        for (const Vec3& p : pts)
            rms += (Length(p - c) - rho) * (Length(p - c) - rho) / double(pts.size());
        rms = std::sqrt(rms);
        ok = rho > 0.0 && IsFinite(c) && rms <= 0.05 * rho;
    }
    for (const auto& [i, si] : singles) {
        const Vec3 P = spheres[si].center_mm + res.highlights[i][si].normal * R;
        const Vec3 l = res.highlights[i][si].direction;
        // |P + t l − c| = ρ, the root in front of the sphere.
        const Vec3 q = P - c;
        const double bq = Dot(q, l), disc = bq * bq - (Dot(q, q) - rho * rho);
        const double t = disc >= 0.0 ? -bq + std::sqrt(disc) : -1.0;
        if (!ok || !(t > 0.0)) {
            res.has_positions = false;
            res.positions_note = photos[i] + ": a highlight on one sphere only" +
                                 (ok ? std::string(", whose ray misses the dome of the other lights")
                                     : Fmt(" (and %.0f other lights do not fix a dome: %.0f needed, on a sphere within 5 %%)",
                                           double(pts.size()), 8.0));
            return;
        }
        res.positions_mm[i] = P + l * t;
        res.directions[i] = Normalize(res.positions_mm[i]);
    }
    res.positions_note = Fmt("%.0f photo(s) with a highlight on one sphere only: placed where its ray meets the dome "
                             "through the other %.0f lights (radius %.0f mm",
                             double(singles.size()), double(pts.size()), rho) +
                         Fmt(", RMS %.1f mm)", rms, 0.0);
}

// Photo i's light position: the point nearest to every sphere's reflected ray (its highlights
// on the spheres `ok`, at least two).
void LightsRun::Triangulate(size_t i, const std::vector<size_t>& ok) {

    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    std::vector<std::pair<Vec3, Vec3>> rays;
    for (size_t si : ok) {
        const Vec3 P = spheres[si].center_mm + res.highlights[i][si].normal * R;
        const Vec3 l = res.highlights[i][si].direction;
        const Eigen::Vector3d le(l.x, l.y, l.z), pe(P.x, P.y, P.z);
        const Eigen::Matrix3d Pm = Eigen::Matrix3d::Identity() - le * le.transpose();
        S += Pm;
        b += Pm * pe;
        rays.push_back({P, l});
    }
    const Eigen::Vector3d X = S.ldlt().solve(b);
    const Vec3 x(X[0], X[1], X[2]);
    // Rays too close to parallel (a light far away for the spheres' spacing) fix no point.
    const double cond = S.eigenvalues().real().minCoeff();
    bool front = true;
    for (auto& [P, l] : rays)
        front = front && Dot(x - P, l) > 0.0;
    if (!(cond > 1e-4) || !front || !IsFinite(x) || x.z <= 0.0) {
        res.has_positions = false;
        if (res.positions_note.empty())
            res.positions_note = photos[i] + ": the spheres' rays do not meet in front of them (a light too far for their spacing)";
        return;
    }
    res.positions_mm[i] = x;
    res.directions[i] = Normalize(x);  // the light at the object point
    // Near lights: the spheres see different directions; their disagreement is how far each
    // sphere's ray passes from the triangulated point.
    double worst = 0.0;
    for (auto& [P, l] : rays)
        worst = std::max(worst, AngleDeg(l, x - P));
    res.disagreement_deg[i] = worst;
}

// 7. Relative intensities from the matte region (its normal +z).
void LightsRun::Intensities() {
    const int* r = opt.intensity_roi;
    const double px = r[0] + r[2] / 2.0, py = r[1] + r[3] / 2.0;
    Vec3 p_roi;
    if (res.field_width_mm > 0.0) {
        if (cam.Persp()) {
            const Vec3 d = cam.Ray(px, py);
            p_roi = d * (res.camera_distance_mm / -d.z) + Vec3(0, 0, res.camera_distance_mm);
        } else {
            const double mm = res.field_width_mm / W;
            p_roi = Vec3((px - W / 2.0) * mm, (H / 2.0 - py) * mm, 0.0);
        }
    }
    std::vector<double> vals;
    for (size_t i = 0; i < N; ++i) {
        if (res.directions[i].z <= 0.0)
            continue;
        double k = res.directions[i].z;
        if (res.has_positions) {
            const Vec3 s = res.positions_mm[i] - p_roi;
            k = Normalize(s).z * Dot(res.positions_mm[i], res.positions_mm[i]) / Dot(s, s);
        }
        res.intensities[i] = roi_mean[i] / std::max(1e-6, k);
        vals.push_back(res.intensities[i]);
    }
    const double m = Median(vals);
    if (!(m > 0.0))
        throw Error(photos[0] + ": the intensity region is black in every photo");
    for (size_t i = 0; i < N; ++i)
        res.intensities[i] = res.directions[i].z > 0.0 ? res.intensities[i] / m : 1.0;
}

}  // namespace

SphereLightsResult EstimateLights(const std::vector<std::string>& photos, const SphereLightsOptions& opt,
                                  const ProgressFn& progress) {
    if (photos.empty())
        throw Error("lights: no photos");
    return LightsRun(photos, opt, progress).Run();
}

namespace {

void Put(Image& img, int x, int y, const float rgb[3]) {
    if (x < 0 || y < 0 || x >= img.width || y >= img.height)
        return;
    for (int c = 0; c < 3; ++c)
        img.at(x, y, c) = rgb[c];
}

void DrawCircle(Image& img, double cx, double cy, double r, const float rgb[3]) {
    const int K = std::max(64, int(8 * r));
    for (int k = 0; k < K; ++k) {
        const double t = 2 * kPi * k / K;
        Put(img, int(std::floor(cx + r * std::cos(t))), int(std::floor(cy + r * std::sin(t))), rgb);
    }
}

void DrawCross(Image& img, double cx, double cy, int arm, const float rgb[3]) {
    for (int d = -arm; d <= arm; ++d) {
        if (std::abs(d) < 2)
            continue;  // leave the highlight itself visible
        Put(img, int(std::floor(cx)) + d, int(std::floor(cy)), rgb);
        Put(img, int(std::floor(cx)), int(std::floor(cy)) + d, rgb);
    }
}

std::string Stem(const std::string& path) { return std::filesystem::path(path).stem().string(); }

}  // namespace

void WriteLightsDebug(const SphereLightsResult& res, const std::vector<std::string>& photos,
                      const SphereLightsOptions& opt, const std::string& dir) {
    namespace fs = std::filesystem;
    fs::create_directories(dir);
    const float green[3] = {0.1f, 1.0f, 0.1f}, red[3] = {1.0f, 0.1f, 0.1f}, blue[3] = {0.2f, 0.5f, 1.0f};
    PhotoStack stack(photos, opt.encoding, opt.decode);
    const int W = res.width, H = res.height;
    // Each sphere in each photo.
    for (size_t i = 0; i < photos.size(); ++i) {
        Image full(W, H, 3);
        stack.ReadRows(i, 0, H, full.pixels.data());
        for (size_t si = 0; si < res.spheres.size(); ++si) {
            const SphereCircle& c = res.spheres[si].circle;
            const int x0 = std::max(0, int(c.x - 1.2 * c.r)), y0 = std::max(0, int(c.y - 1.2 * c.r));
            const int x1 = std::min(W, int(c.x + 1.2 * c.r) + 1), y1 = std::min(H, int(c.y + 1.2 * c.r) + 1);
            // Crops of small spheres are enlarged (nearest) to at least 240 pixels.
            const int z = std::max(1, 240 / std::max(1, x1 - x0));
            Image crop((x1 - x0) * z, (y1 - y0) * z, 3);
            for (int y = 0; y < crop.height; ++y)
                for (int x = 0; x < crop.width; ++x)
                    for (int ch = 0; ch < 3; ++ch)
                        crop.at(x, y, ch) = full.at(x0 + x / z, y0 + y / z, ch);
            DrawCircle(crop, (c.x - x0) * z, (c.y - y0) * z, c.r * z, green);
            const PhotoHighlight& h = res.highlights[i][si];
            if (h.ok)
                DrawCross(crop, (h.x - x0) * z, (h.y - y0) * z, 8, red);
            WriteImageSrgb8(dir + "/sphere" + std::to_string(si + 1) + "_" + Stem(photos[i]) + ".png", crop);
        }
    }
    // The per-pixel maximum is not kept: the first photo with every circle and highlight trail.
    {
        Image img(W, H, 3);
        stack.ReadRows(0, 0, H, img.pixels.data());
        for (const SphereFit& s : res.spheres)
            DrawCircle(img, s.circle.x, s.circle.y, s.circle.r, green);
        for (size_t i = 0; i < photos.size(); ++i)
            for (size_t si = 0; si < res.spheres.size(); ++si)
                if (res.highlights[i][si].ok)
                    Put(img, int(res.highlights[i][si].x), int(res.highlights[i][si].y), red);
        WriteImageSrgb8(dir + "/spheres.png", img);
    }
    // Polar plot: zenith as radius (0° centre, 90° rim), azimuth as angle, x right, y up.
    {
        const int S = 600;
        const double C = S / 2.0, Rr = S / 2.0 - 20;
        Image img(S, S, 3);
        for (float& v : img.pixels)
            v = 0.02f;
        const float grey[3] = {0.25f, 0.25f, 0.25f};
        for (int zdeg = 30; zdeg <= 90; zdeg += 30)
            DrawCircle(img, C, C, Rr * zdeg / 90.0, grey);
        for (int d = -int(Rr); d <= int(Rr); ++d) {
            Put(img, int(C) + d, int(C), grey);
            Put(img, int(C), int(C) + d, grey);
        }
        for (size_t i = 0; i < photos.size(); ++i) {
            const Vec3 l = res.directions[i];
            if (!(l.z > 0.0))
                continue;
            const double th = ZenithDeg(l) / 90.0 * Rr, ph = std::atan2(l.y, l.x);
            const double px = C + th * std::cos(ph), py = C - th * std::sin(ph);
            for (int dy = -3; dy <= 3; ++dy)
                for (int dx = -3; dx <= 3; ++dx)
                    if (dx * dx + dy * dy <= 9)
                        Put(img, int(px) + dx, int(py) + dy, res.disagreement_deg.empty() || !(res.disagreement_deg[i] > 1.0) ? blue : red);
        }
        WriteImageSrgb8(dir + "/lights_polar.png", img);
    }
}

std::vector<std::string> CollectPhotos(const std::vector<std::string>& args) {
    namespace fs = std::filesystem;
    static const char* kExt[] = {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".exr", ".hdr", ".webp", ".dpx"};
    auto is_image = [](const fs::path& p) {
        std::string e = p.extension().string();
        std::transform(e.begin(), e.end(), e.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
        return std::any_of(std::begin(kExt), std::end(kExt), [&](const char* k) { return e == k; });
    };
    std::vector<std::string> out;
    for (const std::string& a : args) {
        std::error_code ec;
        if (fs::is_directory(a, ec)) {
            std::vector<std::string> found;
            for (const auto& e : fs::directory_iterator(a, ec))
                if (e.is_regular_file(ec) && is_image(e.path()))
                    found.push_back(e.path().string());
            if (found.empty())
                throw Error(a + ": a folder without photos (looked for " + std::string(kExt[0]) + ", .png, .tif, .exr …)");
            std::sort(found.begin(), found.end());
            out.insert(out.end(), found.begin(), found.end());
            continue;
        }
        if (!fs::exists(a, ec))
            throw Error(a + ": no such file or folder");
        std::string e = fs::path(a).extension().string();
        if (e == ".lp" || e == ".json") {
            const LightSet set = ReadLightSet(a);
            for (const LightSample& l : set.lights)
                out.push_back(set.Resolve(l.file));
            continue;
        }
        if (!is_image(a))
            throw Error(a + ": not a photo (by its extension), a folder, an .lp or a capture.json");
        out.push_back(a);
    }
    if (out.size() > kMaxLights)
        throw Error("lights: more than " + std::to_string(kMaxLights) + " photos");
    return out;
}

bool ExifCamera(const std::string& photo, double& focal_mm, double& sensor_mm) {
    auto in = OIIO::ImageInput::open(photo);
    if (!in)
        return false;
    const OIIO::ImageSpec& s = in->spec();
    const float f = s.get_float_attribute("Exif:FocalLength", 0.0f);
    const float f35 = s.get_float_attribute("Exif:FocalLengthIn35mmFilm", 0.0f);
    const float xres = s.get_float_attribute("Exif:FocalPlaneXResolution", 0.0f);
    const int unit = s.get_int_attribute("Exif:FocalPlaneResolutionUnit", 2);
    in->close();
    if (!(f > 0.0f && f < 5000.0f))
        return false;
    // The focal plane resolution is per inch (2) or per centimetre (3) of the full sensor.
    const int width = s.get_int_attribute("Exif:PixelXDimension", s.width);
    if (xres > 0.0f && (unit == 2 || unit == 3) && width > 0) {
        sensor_mm = width / xres * (unit == 2 ? 25.4 : 10.0);
        focal_mm = f;
        return sensor_mm > 1.0 && sensor_mm < 100.0;
    }
    if (f35 > 0.0f && f35 < 5000.0f) {  // the 35 mm equivalent: a 36 mm wide sensor
        focal_mm = f35;
        sensor_mm = 36.0;
        return true;
    }
    return false;
}

}  // namespace screenlit
