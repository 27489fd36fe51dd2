// SPDX-License-Identifier: MIT
// The fit of a capture, stage by stage (FitCapture at the end reads as the list of them):
//   1. check the request and open the photos (FitInputs)
//   2. read the pixels the choices look at (ReadModelSample), choose order, λ, μ (model_choice)
//   3. near field: the object's height on a coarse grid (height_grid), the light field on it
//   4. one projection per light-field node (BuildNodeProjections)
//   5. compact layout: the image's basis, K and steps (BuildCompactLayout, compact_basis)
//   6. the band pipeline: read band k+1 while band k is fitted and band k−1 written (FitBands)
#include "screenlit/fit.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <future>
#include <numeric>

#include "cast_shadows.h"
#include "fit_bands.h"
#include "compact_basis.h"
#include "fit_plan.h"
#include "height_grid.h"
#include "hsh_fit.h"
#include "model_choice.h"
#include "parallel.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/horizon.h"
#include "screenlit/light_field.h"
#include "screenlit/rexr.h"
#include "screenlit/sampled_region.h"
#include "screenlit/staged_output.h"

namespace screenlit {

using namespace fit_stages;

namespace {

// ---- 1. the request and the photos ------------------------------------------------------------


// Checks what can be checked before a photo is opened; returns the photos' paths.
std::vector<std::string> CheckFitRequest(const LightSet& set, const FitOptions& opt, const std::string& out) {
    const size_t N = set.lights.size();
    if (N < 4)
        throw Error(set.source + ": " + std::to_string(N) + " photos; an HSH fit needs at least 4 (order 1)");
    if (opt.layout != "compact" && opt.layout != "full")
        throw Error("--layout: expected compact or full, got '" + opt.layout + "'");
    if (opt.components < 0 || opt.components > kRexrMaxComponents)
        throw Error("--components: " + std::to_string(opt.components) + " is outside 1.." +
                    std::to_string(kRexrMaxComponents));
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    if (opt.order != 0) {
        if (opt.order < 1 || opt.order > kMaxHshOrder)
            throw Error("--order: " + std::to_string(opt.order) + " out of range [1, " + std::to_string(kMaxHshOrder) + "]");
        if (size_t(HshTerms(opt.order)) > N)
            throw Error(set.source + ": order " + std::to_string(opt.order) + " needs at least " +
                        std::to_string(HshTerms(opt.order)) + " photos; this capture has " + std::to_string(N) +
                        " (order " + std::to_string(BestFeasibleOrder(N)) + " fits)");
    }
    // Never overwrite an input.
    std::vector<std::string> inputs = files;
    inputs.push_back(set.source);
    if (!set.black_frame.empty())
        inputs.push_back(set.Resolve(set.black_frame));
    RefuseToOverwriteInput(out, inputs);
    if (!opt.force && std::filesystem::exists(out))
        throw Error(out + ": already exists (use --force to replace it)");
    return files;
}


// ---- 2. the pixels the choices look at ------------------------------------------------------------

struct ModelSample {
    PixelSamples choice;  ///< ≤ 2000 pixels: the (order, λ, μ) choice and the compact layout's K
    PixelSamples basis;   ///< ≤ kBasisPixels pixels: the compact layout's basis
    int gx = 0, gy = 0;   ///< the depth grid (near field)
    std::vector<float> grid;  ///< [light][(k·gx + j)·3 + c]
};

constexpr size_t kChoicePixels = 2000, kBasisPixels = 16384;

// Every choice looks at the same 64 rows spread from top to bottom (all rows of a smaller
// image), whatever the band layout: read from the first band when it holds the whole image,
// else read first (for JPEG a pass over each photo), so that the choices see the object and
// not only the top strip of the frame, and a fit in many bands equals a fit in one. On them:
// the choice pixels (a golden-ratio spread of columns), the basis pixels (evenly spaced
// columns, each row's offset by the same sequence) and the depth grid.
ModelSample ReadModelSample(FitInputs& in, bool depth, const SampleBuf& first) {
    const int W = in.W, H = in.H;
    const size_t N = in.N;
    ModelSample s;
    s.gy = std::min(H, 64);
    s.gx = std::min({W, 256, std::max(2, int(std::lround(double(s.gy) * W / H)))});
    const int gx = s.gx, gy = s.gy, nrows = gy;
    if (depth)
        s.grid.assign(N * size_t(gx) * gy * 3, 0.0f);
    auto grid_x = [&](int j) { return std::min(W - 1, int((j + 0.5) * W / gx)); };
    auto grid_y = [&](int k) { return std::min(H - 1, int((k + 0.5) * H / gy)); };
    auto take = [](PixelSamples& ps, size_t j, size_t i, const float* row, int x, int y) {
        for (int c = 0; c < 3; ++c)
            ps.values[(i * ps.n + j) * 3 + c] = row[size_t(x) * 3 + c];
        ps.x[j] = x;
        ps.y[j] = y;
    };
    s.choice.Resize(N, std::min(size_t(W) * H, kChoicePixels));
    auto column = [&](size_t j) {
        return int(std::fmod(double(j / nrows) * 0.6180339887 + 0.5 * (j % nrows) / nrows, 1.0) * W);
    };
    const size_t per_row = std::min<size_t>(size_t(W), kBasisPixels / size_t(nrows));
    s.basis.Resize(N, per_row * size_t(nrows));
    SampleBuf one;  // one row of every photo, read like a band
    for (int k = 0; k < nrows; ++k) {
        const int y = grid_y(k);
        const bool in_first = in.band_rows >= H;
        if (!in_first)
            in.ReadBand(one, y, 1);
        const double shift = std::fmod(k * 0.6180339887, 1.0);
        for (size_t i = 0; i < N; ++i) {
            const float* row = in_first ? &first.samples[(i * size_t(H) + size_t(y)) * size_t(W) * 3]
                                        : &one.samples[i * size_t(W) * 3];
            for (size_t j = size_t(k); j < s.choice.n; j += size_t(nrows))
                take(s.choice, j, i, row, column(j), y);
            for (size_t q = 0; q < per_row; ++q)
                take(s.basis, size_t(k) * per_row + q, i, row, std::min(W - 1, int((q + shift) * W / per_row)), y);
            if (depth)
                for (int j = 0; j < gx; ++j)
                    for (int c = 0; c < 3; ++c)
                        s.grid[(i * size_t(gx) * gy + size_t(k) * gx + j) * 3 + c] = row[size_t(grid_x(j)) * 3 + c];
        }
    }
    return s;
}


// ---- 5. the compact layout ----------------------------------------------------------------------

struct CompactChoice {
    CompactEncoder encoder;
    double noise_sigma = 0.0;   ///< photo noise per sample, 0–255
    double signal_tail = 0.0;   ///< the signal left out beyond K, 0–255
    double quant_error = 0.0;   ///< 0–255
};

// The basis pixels fitted exactly as the band fit will fit them (near field, the chosen model),
// their colour factored out; the PCA in the relit metric; K from the signal it would leave out
// above the photo noise (σ² from the fits' residuals: their lower quartile, where the model
// fits and what is left is noise); the steps from the model's leave-one-out error.
CompactChoice BuildCompactLayout(const RexrHeader& hdr, const ModelSample& s, const ModelChoice& choice,
                                 const NodeProjections& np, const LightField& field, size_t N, int components) {
    const int T = HshTerms(choice.order), Dm = 3 * T;
    const size_t n = s.basis.n;
    const float eps = CompactModel().chroma_epsilon;
    std::vector<float> z(n * size_t(Dm));
    std::vector<double> residual(n, 0.0);  // per pixel: mean square over its samples
    const int64_t chunks = int64_t((n + 255) / 256);
    ParallelFor(0, chunks, [&](int64_t ch) {
        BlendedProjection bp;
        PsWorkspace ws;
        std::vector<Vec3> lights;
        Eigen::MatrixXf I(Eigen::Index(N), 3);
        std::vector<float> rgb(N * 3);
        for (size_t j = size_t(ch) * 256; j < std::min(n, size_t(ch + 1) * 256); ++j) {
            const double x = s.basis.x[j] + 0.5, y = s.basis.y[j] + 0.5;
            bp.Blend(np, field, x, y, true, false);
            field.VectorsAt(x, y, lights);
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    I(Eigen::Index(i), c) = rgb[i * 3 + c] = s.basis.Pixel(i, j)[c];
            const LambertPixel lp = PhotometricStereo(lights, rgb.data(), ws);
            Eigen::MatrixXf C = bp.P * I;  // T×3
            if (choice.mu > 0.0) {
                const Eigen::VectorXf g = bp.QG * Eigen::Vector3f(float(lp.normal.x), float(lp.normal.y), float(lp.normal.z));
                for (int c = 0; c < 3; ++c)
                    C.col(c) += g * lp.albedo[c];
            }
            residual[j] = double((bp.A * C - I).squaredNorm()) / double(N * 3);
            float chi[3];
            ChromaFactors(lp.albedo[0], lp.albedo[1], lp.albedo[2], eps, chi);
            for (int t = 0; t < T; ++t)
                for (int c = 0; c < 3; ++c)
                    z[j * Dm + size_t(t) * 3 + c] = C(t, c) / chi[c];
        }
    });
    const CompactPca pca = ComputeCompactPca(RelitMetric(hdr), z, n, T);
    // Photo noise: a least-squares residual keeps (N − T)/N of it.
    std::nth_element(residual.begin(), residual.begin() + long(n / 4), residual.end());
    const double sigma2 = residual[n / 4] * double(N) / double(std::max<size_t>(1, N - size_t(T)));
    const size_t centre = size_t(field.NodesY() / 2) * size_t(field.NodesX()) + size_t(field.NodesX() / 2);
    const Eigen::VectorXd noise = ComponentNoise(pca, np.P[centre].cast<double>(), sigma2);
    const std::vector<double> tail = TruncationTail(pca, &noise);
    CompactChoice cc;
    const int K = components > 0 ? std::min(components, std::min(Dm, kRexrMaxComponents))
                                 : ChooseComponents(tail, choice.loocv * 255.0, std::min(Dm, kDefaultMaxComponents));
    cc.noise_sigma = 255.0 * std::sqrt(sigma2);
    cc.signal_tail = tail[size_t(K)];
    cc.quant_error = QuantizationError(choice.loocv * 255.0);
    cc.encoder = MakeCompactEncoder(pca, K, cc.quant_error, eps, z, n);
    return cc;
}


RexrHeader MakeHeader(const FitInputs& in, const ModelChoice& choice, const FitOptions& opt) {
    RexrHeader hdr;
    hdr.width = in.W;
    hdr.height = in.H;
    hdr.order = choice.order;
    hdr.light_directions = in.dirs;
    Vec3 mean;
    double cone = 0;
    for (const Vec3& d : in.dirs) {
        mean += d;
        cone = std::max(cone, ZenithDeg(d));
    }
    hdr.default_light = Normalize(mean);
    hdr.sampled_cone_deg = cone;
    hdr.sampled_hull = SphericalHull(in.dirs);
    hdr.blend_width_deg = opt.blend_width_deg;
    hdr.horizon_azimuths = opt.shadows ? kHorizonAzimuths : 0;
    hdr.has_confidence = true;
    hdr.shadow_softness_deg = kShadowSoftnessDeg;
    hdr.regularization = choice.lambda;
    hdr.lambert_prior = choice.mu;
    if (in.set.geometry && in.set.geometry->config.camera.field_width_mm > 0.0 &&
        in.set.geometry->config.camera.width_px == in.W)
        hdr.pixel_mm = in.set.geometry->config.camera.field_width_mm / in.W;
    hdr.float_coefficients = opt.float_coefficients;
    hdr.color_space = "lin_rec709";
    hdr.input_colorspace = in.stack.EncodingName(0);
    return hdr;
}

// Stages 2–5 on the open photos: every choice made once for the whole image, as a plan
// (fit_plan.h) that tile jobs can share. When one band holds the whole image it is read into
// `first` (the choices read their rows from it; the band fit then starts from it).
FitPlan MakePlan(FitInputs& in, const FitOptions& opt, SampleBuf& first) {
    const LightSet& set = in.set;
    const int W = in.W, H = in.H;
    const size_t N = in.N;
    if (in.band_rows >= H)
        in.ReadBand(first, 0, in.band_rows);
    FitPlan p;
    p.photos = N;
    p.band_rows = in.band_rows;
    p.encoding = in.stack.EncodingName(0);
    p.key = FitPlanKey(set, opt, W, H, p.encoding);

    // 2. The pixels the choices look at; order, λ and μ by leave-one-out cross-validation.
    const bool depth = set.geometry != nullptr && opt.depth;
    ModelSample sample = ReadModelSample(in, depth, first);
    // The photos' noise floor, then the model chosen on the pixels that hold a signal above it (a
    // frame of dark cloth would otherwise choose the model that fits the cloth's noise best).
    p.noise_floor = NoiseFloor(in.dirs, sample.choice, 2);
    PixelSamples signal = SignalPixels(in.dirs, sample.choice, p.noise_floor, 200);
    // 2b. The reflectance layer when the pixels with a signal show lobes (at least kLobeShare of
    // them); the choices are then made on what the lobes leave.
    bool lobes = false;
    if (opt.reflectance) {
        p.clip = ClipLevels(in);
        p.lobe_share_sample =
            SampleLobes(in.dirs, p.clip, p.noise_floor, signal, sample.choice, sample.basis, p.lobe_prior);
        lobes = p.lobe_share_sample >= kLobeShare;
        if (lobes)
            signal = SignalPixels(in.dirs, sample.choice, p.noise_floor, 200);
        else
            p.clip.clear(), p.lobe_prior = LobePrior();
    }
    const ModelChoice choice = ChooseModel(in.dirs, signal, opt.order, opt.lambda, opt.lambert_prior);
    p.lambda = choice.lambda;
    p.mu = choice.mu;
    p.loocv = choice.loocv;

    // 3. Near field: the light at each point of the object, on its estimated surface.
    std::vector<float> heights;
    if (depth) {
        const LightField plane(set, W, H);
        const double pixel_mm = set.geometry->config.camera.field_width_mm / W;
        for (double z : EstimateHeights(plane, sample.grid, N, sample.gx, sample.gy, W, H, pixel_mm))
            heights.push_back(float(z));
        p.depth_min_mm = *std::min_element(heights.begin(), heights.end());
        p.depth_max_mm = *std::max_element(heights.begin(), heights.end());
    }
    p.hdr = MakeHeader(in, choice, opt);
    p.hdr.has_reflectance = lobes;
    if (!heights.empty()) {
        p.hdr.height_grid_w = sample.gx;
        p.hdr.height_grid_h = sample.gy;
        p.hdr.height_grid_mm = heights;
    }
    const RexrHeader& h = p.hdr;
    const LightField field(set, W, H, 17, 13,
                           HeightGridFunction(h.height_grid_mm, h.height_grid_w, h.height_grid_h, W, H));

    // 4–5. The projections of the light field's nodes; the compact layout's basis, K and steps.
    if (opt.layout == "compact") {
        const NodeProjections np = BuildNodeProjections(field, choice, N);
        const CompactChoice cc = BuildCompactLayout(p.hdr, sample, choice, np, field, N, opt.components);
        p.compact = true;
        p.hdr.layout = "compact";
        p.hdr.compact = cc.encoder.model;
        p.encoder = cc.encoder;
        p.noise_sigma = cc.noise_sigma;
        p.signal_tail = cc.signal_tail;
        p.quant_error = cc.quant_error;
    }
    return p;
}

// What the band fit needs beyond the plan: the light field on the plan's surface, one
// projection per node (one node in the far field), the fitter. Built the same way from a plan
// read back from disk as from the plan just made, so every tile fits as the whole image would.
struct BandEngine {
    LightField field;
    NodeProjections np;
    std::unique_ptr<BandFitter> fitter;

    BandEngine(const LightSet& set, const FitPlan& p)
        : field(set, p.hdr.width, p.hdr.height, 17, 13,
                HeightGridFunction(p.hdr.height_grid_mm, p.hdr.height_grid_w, p.hdr.height_grid_h, p.hdr.width,
                                   p.hdr.height)) {
        ModelChoice choice;
        choice.order = p.hdr.order;
        choice.lambda = p.lambda;
        choice.mu = p.mu;
        choice.loocv = p.loocv;
        np = BuildNodeProjections(field, choice, p.photos);
        if (p.compact)
            AddCompactEncoder(np, p.encoder);
        // Pixels share a node blend over spans of a row: in the near field at most 64 spans per
        // row (the light changes by well under 0.5° across a span on a 5 cm object at 30 cm); in
        // the far field 256 pixels, so that a span's samples stay in the L2 cache.
        const int W = p.hdr.width;
        fitter.reset(new BandFitter{p.hdr, field, np, p.compact ? &p.encoder : nullptr, p.photos, W,
                                    HshTerms(choice.order), field.NearField() ? std::max(1, (W + 63) / 64) : std::min(W, 256),
                                    choice.mu, {}, MakeShadowCheckPlan(p.hdr), p.noise_floor, p.clip, p.lobe_prior});
        fitter->bdef.resize(size_t(fitter->T));
        HshBasis(choice.order, p.hdr.default_light, fitter->bdef.data());
    }
};

void FillReport(const FitPlan& p, FitReport& rep) {
    rep.width = p.hdr.width;
    rep.height = p.hdr.height;
    rep.photos = p.photos;
    rep.encoding = p.encoding;
    rep.layout = p.compact ? "compact" : "full";
    rep.order = p.hdr.order;
    rep.lambda = p.lambda;
    rep.lambert_prior = p.mu;
    rep.loocv_rmse = p.loocv * 255.0;
    rep.depth_min_mm = p.depth_min_mm;
    rep.depth_max_mm = p.depth_max_mm;
    rep.reflectance = p.hdr.has_reflectance;
    rep.lobe_share_sample = p.lobe_share_sample;
    if (p.compact) {
        rep.components = p.hdr.compact.components;
        rep.compact_step = p.hdr.compact.step;
        rep.noise_sigma = p.noise_sigma;
        rep.signal_tail = p.signal_tail;
        rep.quant_error = p.quant_error;
    }
}

// The cast shadows of the bands gathered, handed to the writer, and said in the report.
void FinishShadows(CastShadowBuilder* shadows, RexrWriter& writer, FitReport& rep) {
    if (!shadows) {
        rep.cast_shadows = "none: not asked for (--no-shadows)";
        return;
    }
    CastShadows cs = shadows->Finish();
    rep.cast_shadows = cs.note;
    rep.shadows_stored = !cs.codes.empty();
    writer.SetCastShadows(std::move(cs.codes), cs.note);
}

void CheckPlanFits(const FitPlan& p, const FitInputs& in, const FitOptions& opt, const std::string& plan_path) {
    if (p.key != FitPlanKey(in.set, opt, in.W, in.H, in.stack.EncodingName(0)))
        throw Error(plan_path + ": made for another capture or other options than " + in.set.source +
                    " with these (remove the tiles' folder to start again)");
}

}  // namespace

FitReport FitCapture(const LightSet& set, const FitOptions& opt, const std::string& out, const ProgressFn& progress) {
    FitInputs in(set, opt, CheckFitRequest(set, opt, out));
    SampleBuf bufs[2];
    if (progress)
        progress(0, size_t(in.H));
    const FitPlan plan = MakePlan(in, opt, bufs[0]);
    if (in.band_rows < in.H)
        in.ReadBand(bufs[0], 0, in.band_rows);
    FitReport rep;
    FillReport(plan, rep);
    const BandEngine engine(set, plan);
    // 6. The bands, and the cast shadows from them.
    RexrWriter writer(out, plan.hdr, opt.force);
    std::unique_ptr<CastShadowBuilder> shadows;
    if (plan.hdr.horizon_azimuths > 0)
        shadows = std::make_unique<CastShadowBuilder>(plan.hdr);
    std::vector<RowSq> sq;
    size_t lobe_pixels = 0;
    FitBands(in, *engine.fitter, bufs, 0, in.H, sq,
             [&writer, &shadows, &lobe_pixels](const RexrBand& b, const RowSq*, const std::vector<ShadowSample>& s) {
                 writer.WriteBand(b);
                 if (shadows)
                     shadows->AddBand(b, s);
                 lobe_pixels += CountLobes(b);
             },
             progress);
    rep.lobe_share = double(lobe_pixels) / (double(in.W) * in.H);
    AddRowStats(sq, in.N, in.W, in.H, rep);
    FinishShadows(shadows.get(), writer, rep);
    writer.SetFitRmse(rep.rmse);
    writer.SetCompactRmse(rep.compact_rmse_added);
    writer.Finish();
    return rep;
}

namespace {

bool PlanCurrent(const FitInputs& in, const FitOptions& opt, const std::string& plan_path) {
    std::error_code ec;
    if (!std::filesystem::exists(plan_path, ec))
        return false;
    try {
        return ReadFitPlan(plan_path).key == FitPlanKey(in.set, opt, in.W, in.H, in.stack.EncodingName(0));
    } catch (const Error&) {
        return false;
    }
}

bool PartDone(const std::string& part, uint64_t id, const RexrHeader& hdr, int y0, int y1) {
    std::error_code ec;
    if (!std::filesystem::exists(part, ec))
        return false;
    try {
        const TilePartReader done(part, id, hdr);
        return done.Y0() == y0 && done.Y1() == y1;
    } catch (const Error&) {
        return false;
    }
}

std::vector<std::string> PhotoFiles(const LightSet& set) {
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    return files;
}

}  // namespace

bool FitPlanCurrent(const LightSet& set, const FitOptions& opt, const std::string& plan) {
    const FitInputs in(set, opt, PhotoFiles(set));
    return PlanCurrent(in, opt, plan);
}

int FitPlanHeight(const std::string& plan) { return ReadFitPlan(plan).hdr.height; }

bool TilePartDone(const std::string& part, const std::string& plan_path, int tile, int tiles) {
    try {
        const FitPlan plan = ReadFitPlan(plan_path);
        const auto ranges = TileRows(plan.hdr.height, tiles);
        if (tile < 0 || size_t(tile) >= ranges.size())
            return false;
        return PartDone(part, FitPlanId(plan_path), plan.hdr, ranges[size_t(tile)].first, ranges[size_t(tile)].second);
    } catch (const Error&) {
        return false;
    }
}

std::pair<int, int> ReadTilePart(const std::string& part, const std::string& plan_path) {
    const FitPlan plan = ReadFitPlan(plan_path);
    TilePartReader reader(part, FitPlanId(plan_path), plan.hdr);
    RexrBand band;
    std::vector<RowSq> rows;
    std::vector<ShadowSample> samples;
    while (reader.Next(band, rows, samples)) {
    }
    return {reader.Y0(), reader.Y1()};
}

int FitPlanStage(const LightSet& set, const FitOptions& opt, const std::string& out, const std::string& plan_path) {
    FitInputs in(set, opt, CheckFitRequest(set, opt, out));
    if (PlanCurrent(in, opt, plan_path))  // a rerun: keep the plan its parts were made with
        return in.H;
    SampleBuf first;
    WriteFitPlan(MakePlan(in, opt, first), plan_path);
    return in.H;
}

bool FitTileStage(const LightSet& set, const FitOptions& opt, const std::string& plan_path, int tile, int tiles,
                  const std::string& part, const ProgressFn& progress) {
    const std::vector<std::string> files = PhotoFiles(set);
    FitInputs in(set, opt, files);
    const FitPlan plan = ReadFitPlan(plan_path);
    CheckPlanFits(plan, in, opt, plan_path);
    const std::vector<std::pair<int, int>> ranges = TileRows(in.H, tiles);
    if (tile < 0 || size_t(tile) >= ranges.size())
        throw Error(part + ": tile " + std::to_string(tile) + " of " + std::to_string(ranges.size()) +
                    " (the image has " + std::to_string(in.H) + " rows)");
    const int y0 = ranges[size_t(tile)].first, y1 = ranges[size_t(tile)].second;
    RefuseToOverwriteInput(part, files);
    const uint64_t id = FitPlanId(plan_path);
    if (PartDone(part, id, plan.hdr, y0, y1))
        return false;
    const BandEngine engine(set, plan);
    SampleBuf bufs[2];
    in.ReadBand(bufs[0], y0, std::min(in.band_rows, y1 - y0));
    TilePartWriter writer(part, id, plan.hdr, y0, y1);
    std::vector<RowSq> sq;
    FitBands(in, *engine.fitter, bufs, y0, y1, sq,
             [&writer](const RexrBand& b, const RowSq* r, const std::vector<ShadowSample>& s) { writer.Write(b, r, s); },
             progress);
    writer.Finish();
    return true;
}

FitReport FitAssembleStage(const std::string& plan_path, const std::vector<std::string>& parts, const std::string& out,
                           bool force, const ProgressFn& progress) {
    const FitPlan plan = ReadFitPlan(plan_path);
    const uint64_t id = FitPlanId(plan_path);
    FitReport rep;
    FillReport(plan, rep);
    const int H = plan.hdr.height;
    // The parts, in row order, must cover the image exactly once; each is checked before a pixel is written.
    std::vector<std::unique_ptr<TilePartReader>> readers;
    for (const std::string& p : parts)
        readers.push_back(std::make_unique<TilePartReader>(p, id, plan.hdr));
    std::sort(readers.begin(), readers.end(), [](const auto& a, const auto& b) { return a->Y0() < b->Y0(); });
    int next = 0;
    for (size_t i = 0; i < readers.size(); ++i) {
        if (readers[i]->Y0() != next)
            throw Error(out + ": the tile parts do not cover rows " + std::to_string(next) + ".." +
                        std::to_string(readers[i]->Y0()) + " (a tile is missing or two overlap)");
        next = readers[i]->Y1();
    }
    if (next != H)
        throw Error(out + ": the tile parts end at row " + std::to_string(next) + " of " + std::to_string(H));
    // The parts' bands regrouped into the single fit's bands (plan.band_rows from row 0).
    RexrWriter writer(out, plan.hdr, force);
    std::unique_ptr<CastShadowBuilder> shadows;
    if (plan.hdr.horizon_azimuths > 0)
        shadows = std::make_unique<CastShadowBuilder>(plan.hdr);
    const ShadowCheckPlan check = MakeShadowCheckPlan(plan.hdr);
    const size_t per_check_row = size_t(check.PerRow(plan.hdr.width)) * check.lights.size();
    std::vector<RowSq> sq, band_sq;
    std::vector<ShadowSample> samples, band_samples, out_samples;  // the check's, in row order
    size_t taken_samples = 0;
    RexrBand in_band, out_band;
    const bool compact = plan.compact;
    const unsigned parts_mask = FitParts(compact, plan.hdr.has_reflectance);
    const int K = compact ? plan.hdr.compact.components : 0, T = plan.hdr.Terms(), W = plan.hdr.width;
    int filled = 0;
    auto start_band = [&](int y0) {
        out_band.Resize(y0, std::min(plan.band_rows, H - y0), W, T, K, parts_mask);
        filled = 0;
    };
    start_band(0);
    for (auto& r : readers)
        while (r->Next(in_band, band_sq, band_samples)) {
            sq.insert(sq.end(), band_sq.begin(), band_sq.end());
            samples.insert(samples.end(), band_samples.begin(), band_samples.end());
            for (int taken = 0; taken < in_band.rows;) {
                const int n = std::min(in_band.rows - taken, out_band.rows - filled);
                CopyRows(in_band, taken, out_band, filled, n);
                taken += n;
                filled += n;
                if (filled == out_band.rows) {
                    writer.WriteBand(out_band);
                    if (shadows) {
                        size_t rows_checked = 0;
                        for (int y = out_band.y0; y < out_band.y0 + out_band.rows; ++y)
                            rows_checked += check.Row(y) ? 1 : 0;
                        const size_t count = rows_checked * per_check_row;
                        out_samples.assign(samples.begin() + ptrdiff_t(taken_samples),
                                           samples.begin() + ptrdiff_t(taken_samples + count));
                        taken_samples += count;
                        shadows->AddBand(out_band, out_samples);
                    }
                    if (progress)
                        progress(size_t(out_band.y0 + out_band.rows), size_t(H));
                    if (out_band.y0 + out_band.rows < H)
                        start_band(out_band.y0 + out_band.rows);
                }
            }
        }
    AddRowStats(sq, plan.photos, plan.hdr.width, H, rep);
    FinishShadows(shadows.get(), writer, rep);
    writer.SetFitRmse(rep.rmse);
    writer.SetCompactRmse(rep.compact_rmse_added);
    writer.Finish();
    return rep;
}

std::vector<std::pair<int, int>> TileRows(int height, int tiles) {
    if (tiles < 1)
        throw Error("--tiles: expected at least 1, got " + std::to_string(tiles));
    // Boundaries on multiples of 16 rows (a JPEG's MCU rows decode once), as even as that allows.
    const int units = (height + 15) / 16;
    const int n = std::min(tiles, units);
    std::vector<std::pair<int, int>> r;
    for (int i = 0; i < n; ++i) {
        const int a = std::min(height, int(int64_t(units) * i / n) * 16);
        const int b = i + 1 == n ? height : std::min(height, int(int64_t(units) * (i + 1) / n) * 16);
        r.emplace_back(a, b);
    }
    return r;
}

}  // namespace screenlit
