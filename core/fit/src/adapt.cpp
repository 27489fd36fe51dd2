// SPDX-License-Identifier: MIT
#include "screenlit/adapt.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "json_reader.h"
#include "screenlit/error.h"
#include "screenlit/fit.h"
#include "screenlit/hsh.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/plot.h"
#include "screenlit/render.h"
#include "screenlit/rexr.h"
#include "screenlit/simulator.h"
#include "screenlit/staged_output.h"

namespace fs = std::filesystem;

namespace screenlit {

namespace {


// ---------------------------------------------------------------------------------
// Sources

class SimulatedSource : public CaptureSource {
public:
    SimulatedSource(std::string scene, std::string material, double noise, uint64_t seed, bool png)
        : m_scene(ParseSceneKind(scene)), m_material_name(material), m_noise(noise), m_seed(seed), m_png(png) {
        m_material.kind = ParseMaterialKind(material);
        m_scene_name = std::move(scene);
    }
    std::string Name() const override { return "simulated " + m_material_name + " " + m_scene_name; }
    std::string PhotoExtension(const CaptureConfig&) const override { return m_png ? "png" : "exr"; }

    bool Acquire(const CapturePlan& round, const std::string& dir, std::string& message) override {
        (void)message;
        fs::create_directories(fs::path(dir) / "images");
        SimulateOptions so;
        so.noise_sigma = m_noise;
        // One noise stream per round: the seed and the round folder's name.
        so.seed = m_seed * 1000003u + std::hash<std::string>{}(fs::path(dir).filename().string());
        Simulator sim(round, m_scene, m_material, so);
        auto write = [&](const std::string& path, const Image& img) {
            if (fs::exists(path))
                return;  // resumed: the photo is already there
            if (m_png)
                WriteImageSrgb8(path, img);
            else
                WriteImage(path, img, PixelType::Float);
        };
        for (size_t i = 0; i < round.shots.size(); ++i)
            write(dir + "/" + round.shots[i].file, sim.RenderShot(i));
        if (!round.black_file.empty())
            write(dir + "/" + round.black_file, sim.RenderBlack());
        if (!fs::exists(dir + "/capture.json"))
            WritePlanFiles(round, dir, false);
        return true;
    }

    double TruthRmse(const CaptureConfig& cfg, const std::string& rexr) override {
        // Distant lights spread over the monitors' directions, as a fine patch grid sees them.
        std::vector<Vec3> dirs;
        for (const PatchSpec& ps : NextPatches(cfg, {}, 24, 16, 16)) {
            const Monitor& mon = cfg.monitors[size_t(ps.monitor)];
            dirs.push_back(Normalize(PatchLightVector(mon, mon.RectCorners(ps.rect), Vec3(), cfg.light_model)));
        }
        CapturePlan plan = MakePlan(cfg, "exr");
        Simulator sim(plan, m_scene, m_material, SimulateOptions{});
        RexrReader reader(rexr);
        double sq = 0.0;
        size_t n = 0;
        for (const Vec3& l : dirs) {
            const Image truth = sim.RenderDistant(l), relit = RelightFile(reader, l, RelightMode::Relit);
            if (truth.pixels.size() != relit.pixels.size())
                throw Error(rexr + ": size differs from the simulated camera's");
            for (size_t k = 0; k < truth.pixels.size(); ++k) {
                const double d = 255.0 * (double(relit.pixels[k]) - truth.pixels[k]);
                sq += d * d;
            }
            n += truth.pixels.size();
        }
        return std::sqrt(sq / double(n));
    }

private:
    SceneKind m_scene;
    std::string m_scene_name, m_material_name;
    Material m_material;
    double m_noise;
    uint64_t m_seed;
    bool m_png;
};

class FolderSource : public CaptureSource {
public:
    std::string Name() const override { return "capture folder"; }
    std::string PhotoExtension(const CaptureConfig& cfg) const override { return cfg.photo_extension; }

    bool Acquire(const CapturePlan& round, const std::string& dir, std::string& message) override {
        if (!fs::exists(dir + "/capture.json")) {
            // First visit: the patterns to show and the manifest of the photos to take.
            fs::create_directories(fs::path(dir) / "images");
            WritePlanFiles(round, dir, true);
        }
        std::vector<std::string> expected;
        for (const Shot& s : round.shots)
            expected.push_back(s.file);
        if (!round.black_file.empty())
            expected.push_back(round.black_file);
        // Photos that are not in the plan: a mistake to point out, not to guess about.
        std::set<std::string> names;
        for (const std::string& f : expected)
            names.insert(fs::path(f).filename().string());
        std::error_code ec;
        for (const auto& e : fs::directory_iterator(fs::path(dir) / "images", ec)) {
            const std::string n = e.path().filename().string();
            if (!n.empty() && n[0] != '.' && !names.count(n))
                throw Error(e.path().string() + ": not a photo of this round's plan (expected " +
                            fs::path(expected.front()).filename().string() + " … " +
                            fs::path(expected.back()).filename().string() + ", see " + dir + "/capture.json)");
        }
        std::vector<std::string> missing;
        for (const std::string& f : expected)
            if (!fs::exists(dir + "/" + f))
                missing.push_back(f);
        if (!missing.empty()) {
            std::ostringstream m;
            m << "shoot " << missing.size() << " of " << expected.size() << " photos: show each pattern of " << dir
              << "/patterns/ full screen and save the photo as " << dir << "/" << missing.front();
            if (missing.size() > 1)
                m << " … " << fs::path(missing.back()).filename().string();
            const double e = round.shots.front().exposure;
            if (e != 1.0) {
                char buf[160];
                std::snprintf(buf, sizeof buf, ", at %g× the first round's exposure (+%g stops: a %g× longer shutter)", e,
                              std::log2(e), e);
                m << buf;
            }
            m << " (the list is in " << dir << "/capture.json), then run this command again";
            message = m.str();
            return false;
        }
        // Every photo there: they must be readable and of one size (checked by opening them).
        std::vector<std::string> paths;
        for (const std::string& f : expected)
            paths.push_back(dir + "/" + f);
        PhotoStack check(paths, InputEncoding::Auto);
        return true;
    }
};

// ---------------------------------------------------------------------------------
// State: DIR/adapt.json

struct RoundState {
    AdaptRound info;
    std::vector<PatchSpec> patches;
};

struct State {
    std::string config_json;
    double irradiance_unit = 0.0;
    std::vector<RoundState> rounds;
};

std::string StatePath(const std::string& dir) { return dir + "/adapt.json"; }
std::string RoundDir(const std::string& dir, int k) { return dir + "/round_" + std::to_string(k); }

void SaveState(const std::string& dir, const State& st) {
    nlohmann::json j;
    j["format"] = "screenlit-adapt";
    j["version"] = 1;
    j["config"] = nlohmann::json::parse(st.config_json);
    j["irradiance_unit"] = st.irradiance_unit;
    nlohmann::json rounds = nlohmann::json::array();
    for (const RoundState& r : st.rounds) {
        nlohmann::json p = nlohmann::json::array();
        for (const PatchSpec& ps : r.patches)
            p.push_back({ps.monitor, ps.rect.x, ps.rect.y, ps.rect.w, ps.rect.h});
        rounds.push_back({{"iteration", r.info.iteration},
                          {"order", r.info.order},
                          {"samples", r.info.samples},
                          {"patch_px", {r.info.patch_w, r.info.patch_h}},
                          {"exposure", r.info.exposure},
                          {"rmse", r.info.rmse < 0 ? nlohmann::json(nullptr) : nlohmann::json(r.info.rmse)},
                          {"truth_rmse", r.info.truth_rmse < 0 ? nlohmann::json(nullptr) : nlohmann::json(r.info.truth_rmse)},
                          {"patches", p}});
    }
    j["rounds"] = rounds;
    WriteTextFile(StatePath(dir), j.dump(1) + "\n");
}

State LoadState(const std::string& dir, const CaptureConfig& cfg) {
    State st;
    st.config_json = cfg.json;
    const std::string path = StatePath(dir);
    if (!fs::exists(path))
        return st;
    nlohmann::json j = JsonReader::ParseFile(path);
    JsonReader r(j, path);
    if (r.String("format", "") != "screenlit-adapt")
        r.Fail("not a screenlit adapt state file");
    if (j["config"].dump() != nlohmann::json::parse(cfg.json).dump())
        throw Error(dir + ": this adaptive capture was started with another configuration than " + cfg.source +
                    " (see " + path + "); use a new folder");
    st.irradiance_unit = r.At("irradiance_unit").Number(1e-12, 1e6);
    JsonReader rounds = r.At("rounds");
    for (size_t i = 0; i < rounds.Size(); ++i) {
        JsonReader e = rounds.At(i);
        RoundState rs;
        rs.info.iteration = e.At("iteration").Int(1, 1000);
        if (rs.info.iteration != int(i) + 1)
            e.At("iteration").Fail("rounds out of sequence");
        rs.info.order = e.At("order").Int(1, kMaxHshOrder);
        rs.info.samples = size_t(e.At("samples").Number(1, double(kMaxLights)));
        auto px = e.At("patch_px").Numbers<2>(1, 32768);
        rs.info.patch_w = int(px[0]);
        rs.info.patch_h = int(px[1]);
        rs.info.exposure = e.Number("exposure", 1.0, 1.0 / 1024, 1024.0);
        rs.info.truth_rmse =
            !e.Has("truth_rmse") || e.Raw()["truth_rmse"].is_null() ? -1.0 : e.At("truth_rmse").Number(0.0, 1e6);
        rs.info.rmse = e.Raw()["rmse"].is_null() ? -1.0 : e.At("rmse").Number(0.0, 1e6);
        JsonReader p = e.At("patches");
        if (p.Size() < 1 || p.Size() > kMaxLights)
            p.Fail("expected 1 to " + std::to_string(kMaxLights) + " patches");
        for (size_t k = 0; k < p.Size(); ++k) {
            auto a = p.At(k).Numbers<5>(0, 32768);
            PatchSpec ps;
            ps.monitor = int(a[0]);
            if (ps.monitor >= int(cfg.monitors.size()))
                p.At(k).Fail("no such monitor");
            ps.rect = {int(a[1]), int(a[2]), int(a[3]), int(a[4])};
            const Monitor& m = cfg.monitors[size_t(ps.monitor)];
            if (ps.rect.w < 1 || ps.rect.h < 1 || ps.rect.x + ps.rect.w > m.width_px ||
                ps.rect.y + ps.rect.h > m.height_px)
                p.At(k).Fail("patch off-screen");
            rs.patches.push_back(ps);
        }
        st.rounds.push_back(rs);
    }
    return st;
}

// The plan of one round, its files relative to the round's folder.
CapturePlan RoundPlan(const CaptureConfig& cfg, const RoundState& r, double unit, const std::string& ext) {
    CaptureConfig c = cfg;
    c.patches = r.patches;
    c.black_frame = cfg.black_frame && r.info.iteration == 1;  // one black frame serves every round
    c.irradiance_unit = unit;
    CapturePlan p = MakePlan(c, ext);
    for (Shot& s : p.shots)
        s.exposure = r.info.exposure;
    return p;
}

double MeanIntensity(const CapturePlan& p) {
    double sum = 0.0;
    for (const Shot& s : p.shots)
        sum += s.intensity;
    return sum / double(p.shots.size());
}

// The exposure that brings a round's mean light back to round 1's, in whole stops (what a
// photographer sets), at most 8 stops.
double RoundExposure(const CaptureConfig& cfg, const State& st, const RoundState& r, const std::string& ext) {
    const double first = MeanIntensity(RoundPlan(cfg, st.rounds.front(), st.irradiance_unit, ext));
    RoundState unexposed = r;
    unexposed.info.exposure = 1.0;
    const double now = MeanIntensity(RoundPlan(cfg, unexposed, st.irradiance_unit, ext));
    const double stops = std::clamp(std::round(std::log2(first / now)), 0.0, 8.0);
    return std::exp2(stops);
}

// The whole capture so far, its files relative to DIR.
CapturePlan CumulativePlan(const CaptureConfig& cfg, const State& st, const std::string& ext) {
    CapturePlan all;
    all.config = cfg;
    all.irradiance_unit = st.irradiance_unit;
    for (const RoundState& r : st.rounds) {
        const std::string pre = "round_" + std::to_string(r.info.iteration) + "/";
        CapturePlan p = RoundPlan(cfg, r, st.irradiance_unit, ext);
        for (Shot s : p.shots) {
            s.index = int(all.shots.size());
            s.file = pre + s.file;
            for (std::string& f : s.patterns)
                f = pre + f;
            all.shots.push_back(s);
        }
        if (!p.black_file.empty()) {
            all.black_file = pre + p.black_file;
            all.black_patterns = p.black_patterns;
            for (std::string& f : all.black_patterns)
                f = pre + f;
        }
    }
    return all;
}

// Patch size for a capture of `samples` photos: the screens' area shared among the
// samples, 80 % filled, in monitor 0's aspect.
void PatchSize(const CaptureConfig& cfg, size_t samples, int& w, int& h) {
    const Monitor& m = cfg.monitors[0];
    const double area = double(m.width_px) * m.height_px * double(cfg.monitors.size()) / double(samples);
    const double aspect = double(m.width_px) / m.height_px;
    w = int(0.8 * std::sqrt(area * aspect));
    h = int(0.8 * std::sqrt(area / aspect));
    for (const Monitor& mon : cfg.monitors) {
        w = std::min(w, mon.width_px);
        h = std::min(h, mon.height_px);
    }
}

size_t TargetSamples(int order, size_t previous, const AdaptOptions& opt) {
    const size_t by_order = size_t(std::ceil(opt.samples_per_term * HshTerms(order)));
    return std::min(opt.max_samples, std::max(by_order, previous + (previous + 1) / 2));
}

void WriteReport(const std::string& dir, const State& st, const AdaptOptions& opt, const std::string& title) {
    std::string csv = "iteration,order,samples,rmse\n", truth_csv = "iteration,order,samples,rmse,truth_rmse\n";
    PlotSeries s{"leave-one-out", {}, {}}, tr{"vs truth", {}, {}};
    for (const RoundState& r : st.rounds) {
        if (r.info.rmse < 0)
            continue;
        char line[160];
        std::snprintf(line, sizeof line, "%d,%d,%zu,%.4f\n", r.info.iteration, r.info.order, r.info.samples,
                      r.info.rmse);
        csv += line;
        s.x.push_back(double(r.info.samples));
        s.y.push_back(r.info.rmse);
        if (r.info.truth_rmse >= 0) {
            std::snprintf(line, sizeof line, "%d,%d,%zu,%.4f,%.4f\n", r.info.iteration, r.info.order, r.info.samples,
                          r.info.rmse, r.info.truth_rmse);
            truth_csv += line;
            tr.x.push_back(double(r.info.samples));
            tr.y.push_back(r.info.truth_rmse);
        }
    }
    WriteTextFile(dir + "/adapt.csv", csv);
    if (!tr.x.empty())
        WriteTextFile(dir + "/adapt_truth.csv", truth_csv);
    if (s.x.empty())
        return;
    PlotSeries t{"threshold", {0.0, std::max(s.x.back(), 1.0) * 1.05}, {opt.threshold, opt.threshold}};
    PlotSpec ps;
    ps.title = title;
    ps.xlabel = "photos captured";
    ps.ylabel = tr.x.empty() ? "RMSE, leave-one-out (0-255, linear)"
                             : "RMSE (0-255, linear): leave-one-out, and vs the distant-light truth";
    double top = std::max(*std::max_element(s.y.begin(), s.y.end()), opt.threshold);
    if (!tr.y.empty())
        top = std::max(top, *std::max_element(tr.y.begin(), tr.y.end()));
    ps.ymax = top * 1.1;
    std::vector<PlotSeries> series{s};
    if (!tr.x.empty())
        series.push_back(tr);
    series.push_back(t);
    WriteLinePlot(dir + "/adapt.png", ps, series);
}

void CopyFileAtomic(const std::string& from, const std::string& to) {
    StagedFile f(to, true);
    std::error_code ec;
    fs::copy_file(from, f.Path(), fs::copy_options::overwrite_existing, ec);
    if (ec)
        throw Error(to + ": cannot write: " + ec.message());
    f.Commit();
}

}  // namespace

std::unique_ptr<CaptureSource> MakeSimulatedSource(const std::string& scene, const std::string& material,
                                                   double noise, uint64_t seed, bool png) {
    return std::make_unique<SimulatedSource>(scene, material, noise, seed, png);
}

std::unique_ptr<CaptureSource> MakeFolderSource() { return std::make_unique<FolderSource>(); }

std::vector<PatchSpec> NextPatches(const CaptureConfig& cfg, const std::vector<Vec3>& sampled, size_t count, int w,
                                   int h) {
    struct Candidate {
        PatchSpec patch;
        Vec3 dir;
        double gap;  // angle to the nearest sampled or chosen direction
    };
    std::vector<Candidate> cand;
    for (size_t mi = 0; mi < cfg.monitors.size(); ++mi) {
        const Monitor& mon = cfg.monitors[mi];
        if (w > mon.width_px || h > mon.height_px)
            continue;
        const int sx = std::max(1, w / 2), sy = std::max(1, h / 2);
        const int nx = (mon.width_px - w) / sx + 1, ny = (mon.height_px - h) / sy + 1;
        // Centre the candidate grid on the screen.
        const int ox = (mon.width_px - w - (nx - 1) * sx) / 2, oy = (mon.height_px - h - (ny - 1) * sy) / 2;
        for (int iy = 0; iy < ny; ++iy)
            for (int ix = 0; ix < nx; ++ix) {
                PatchSpec ps;
                ps.monitor = int(mi);
                ps.rect = {ox + ix * sx, oy + iy * sy, w, h};
                const Vec3 s = PatchLightVector(mon, mon.RectCorners(ps.rect), Vec3(), cfg.light_model);
                if (!(Length(s) > 0.0) || !IsFinite(s) || Normalize(s).z <= 1e-6)
                    continue;
                cand.push_back({ps, Normalize(s), 1e9});
            }
    }
    for (Candidate& c : cand)
        for (const Vec3& d : sampled)
            c.gap = std::min(c.gap, AngleDeg(c.dir, d));
    std::vector<PatchSpec> out;
    while (out.size() < count) {
        const Candidate* best = nullptr;
        for (const Candidate& c : cand)
            if (!best || c.gap > best->gap + 1e-9 ||
                (std::fabs(c.gap - best->gap) <= 1e-9 && c.dir.z > best->dir.z))  // ties (the first pick): nearest the zenith
                best = &c;
        if (!best || best->gap < 0.5)
            throw Error(cfg.source + ": the monitors cannot hold " + std::to_string(count) + " more distinct " +
                        std::to_string(w) + "x" + std::to_string(h) + " px patches (" + std::to_string(out.size()) +
                        " found at least 0.5 deg from the lights already sampled)");
        out.push_back(best->patch);
        const Vec3 d = best->dir;
        for (Candidate& c : cand)
            c.gap = std::min(c.gap, AngleDeg(c.dir, d));
    }
    return out;
}

AdaptResult RunAdapt(const CaptureConfig& cfg, CaptureSource& source, const AdaptOptions& opt, const std::string& dir,
                     const std::string& out_rexr, const ProgressFn& progress) {
    if (!(opt.threshold > 0.0) || !std::isfinite(opt.threshold))
        throw Error("--threshold " + std::to_string(opt.threshold) + ": must be a positive RMSE (0-255 scale)");
    if (opt.max_order < 1 || opt.max_order > kMaxHshOrder)
        throw Error("--max-order " + std::to_string(opt.max_order) + ": outside 1-" + std::to_string(kMaxHshOrder));
    const size_t first = TargetSamples(1, 0, opt);
    if (opt.max_samples < size_t(HshTerms(1)) + 2 || first < size_t(HshTerms(1)) + 2)
        throw Error("--max-samples " + std::to_string(opt.max_samples) + ": an order-1 fit with cross-validation needs " +
                    std::to_string(HshTerms(1) + 2) + " photos");
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec)
        throw Error(dir + ": cannot create folder: " + ec.message());
    const std::string ext = source.PhotoExtension(cfg);
    State st = LoadState(dir, cfg);
    AdaptResult res;
    auto finish = [&](AdaptResult::Status status, const std::string& msg) {
        res.status = status;
        res.message = msg;
        for (const RoundState& r : st.rounds)
            res.rounds.push_back(r.info);
        return res;
    };
    if (st.rounds.empty()) {
        RoundState r;
        r.info.iteration = 1;
        r.info.order = 1;
        r.info.samples = first;
        PatchSize(cfg, first, r.info.patch_w, r.info.patch_h);
        if (std::min(r.info.patch_w, r.info.patch_h) < opt.min_patch_px)
            throw Error(cfg.source + ": the monitors are too small for " + std::to_string(first) + " patches of at least " +
                        std::to_string(opt.min_patch_px) + " px");
        r.patches = NextPatches(cfg, {}, first, r.info.patch_w, r.info.patch_h);
        CaptureConfig c = cfg;
        c.patches = r.patches;
        st.irradiance_unit = MakePlan(c, ext).irradiance_unit;  // the first round's brightest patch = 1
        st.rounds.push_back(r);
        SaveState(dir, st);
    }
    const std::string title = "Adaptive capture: " + source.Name() + " (" + cfg.source + ")";
    for (;;) {
        RoundState& r = st.rounds.back();
        const std::string rdir = RoundDir(dir, r.info.iteration);
        if (r.info.rmse < 0.0) {
            const CapturePlan plan = RoundPlan(cfg, r, st.irradiance_unit, ext);
            std::string msg;
            if (!source.Acquire(plan, rdir, msg))
                return finish(AdaptResult::Status::WaitingForPhotos,
                              "round " + std::to_string(r.info.iteration) + ": " + msg);
            // Fit everything captured so far at this round's order.
            const CapturePlan all = CumulativePlan(cfg, st, ext);
            WritePlanFiles(all, dir, false);
            const LightSet set = ReadCaptureJson(dir + "/capture.json");
            FitOptions fo;
            fo.order = r.info.order;
            fo.decode = opt.decode;
            fo.encoding = opt.encoding;
            fo.force = true;
            const FitReport rep = FitCapture(set, fo, rdir + "/fit.rexr", progress);
            r.info.rmse = rep.loocv_rmse;
            r.info.truth_rmse = source.TruthRmse(cfg, rdir + "/fit.rexr");
            SaveState(dir, st);
            WriteReport(dir, st, opt, title);
        }
        res.rexr = out_rexr;
        if (r.info.rmse <= opt.threshold) {
            CopyFileAtomic(rdir + "/fit.rexr", out_rexr);
            res.chosen = r.info.iteration;
            return finish(AdaptResult::Status::Done, "threshold reached");
        }
        // Above the threshold: a higher order (up to the maximum) and more, smaller patches.
        const size_t have = r.info.samples;
        auto stop = [&](const std::string& why) {
            const RoundState* best = &st.rounds.front();
            for (const RoundState& q : st.rounds)
                if (q.info.rmse >= 0 && q.info.rmse < best->info.rmse)
                    best = &q;
            CopyFileAtomic(RoundDir(dir, best->info.iteration) + "/fit.rexr", out_rexr);
            res.chosen = best->info.iteration;
            return finish(AdaptResult::Status::ThresholdNotReached, why);
        };
        if (have >= opt.max_samples)
            return stop("maximum of " + std::to_string(opt.max_samples) + " photos reached (--max-samples)");
        const size_t nr = st.rounds.size();
        if (nr >= 3 && r.info.order == opt.max_order && st.rounds[nr - 2].info.order == opt.max_order &&
            r.info.rmse > st.rounds[nr - 2].info.rmse && st.rounds[nr - 2].info.rmse > st.rounds[nr - 3].info.rmse)
            return stop("the error rose in the last two rounds at the maximum order " + std::to_string(opt.max_order) +
                        ": more, smaller patches no longer help (their sharper highlights need a higher order)");
        RoundState next;
        next.info.iteration = r.info.iteration + 1;
        next.info.order = std::min(r.info.order + 1, opt.max_order);
        next.info.samples = TargetSamples(next.info.order, have, opt);
        PatchSize(cfg, next.info.samples, next.info.patch_w, next.info.patch_h);
        if (std::min(next.info.patch_w, next.info.patch_h) < opt.min_patch_px)
            return stop("the next round's patches (" + std::to_string(next.info.patch_w) + "x" +
                        std::to_string(next.info.patch_h) + " px) would be smaller than " +
                        std::to_string(opt.min_patch_px) + " px");
        std::vector<Vec3> sampled;
        for (const Shot& s : CumulativePlan(cfg, st, ext).shots)
            sampled.push_back(s.direction);
        try {
            next.patches = NextPatches(cfg, sampled, next.info.samples - have, next.info.patch_w, next.info.patch_h);
        } catch (const Error& e) {
            return stop(e.what());
        }
        next.info.exposure = RoundExposure(cfg, st, next, ext);
        st.rounds.push_back(next);
        SaveState(dir, st);
    }
}

}  // namespace screenlit
