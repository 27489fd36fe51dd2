// SPDX-License-Identifier: MIT
#include "screenlit/study.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/rexr.h"

namespace fs = std::filesystem;

namespace screenlit {

namespace {

struct ScratchFolder {
    fs::path path;
    ScratchFolder() {
        std::random_device rd;
        path = fs::temp_directory_path() / ("screenlit-study-" + std::to_string(rd()) + std::to_string(rd()));
        fs::create_directories(path);
    }
    ~ScratchFolder() {
        std::error_code ec;
        fs::remove_all(path, ec);
    }
};

struct Model {
    std::string name;
    int order;            // 0 = auto (the default fit)
    RelightMode mode;
};

}  // namespace

StudyResult RunStudy(const LightSet& set, const StudyOptions& opt, const ProgressFn& progress) {
    if (!(opt.fit_below_deg > 0.0 && opt.fit_below_deg < 90.0))
    {
        char deg[32];
        std::snprintf(deg, sizeof deg, "%g", opt.fit_below_deg);
        throw Error(std::string("--fit-below ") + deg + ": outside (0, 90) degrees");
    }
    StudyResult res;
    std::vector<size_t> inside, outside, train, held;
    for (size_t i = 0; i < set.lights.size(); ++i)
        (ZenithDeg(set.lights[i].direction) <= opt.fit_below_deg ? inside : outside).push_back(i);
    res.inside = inside.size();
    res.outside = outside.size();
    if (inside.size() < 4)
        throw Error(set.source + ": only " + std::to_string(inside.size()) + " lights within " +
                    std::to_string(int(opt.fit_below_deg)) + " deg of zenith; the smallest model (hsh1) needs 4");
    for (size_t k = 0; k < inside.size(); ++k)
        (opt.holdout_every > 1 && k % size_t(opt.holdout_every) == size_t(opt.holdout_every) - 1 ? held : train)
            .push_back(inside[k]);
    if (outside.empty())
        res.notes.push_back("no lights beyond " + std::to_string(int(opt.fit_below_deg)) +
                            " deg: only interpolation error is reported");

    std::vector<Model> models;
    for (int o = 1; o <= std::min(opt.max_order, kMaxHshOrder); ++o)
        if (size_t(HshTerms(o)) <= inside.size())
            models.push_back({"hsh" + std::to_string(o), o, RelightMode::Hsh});
        else
            res.notes.push_back("hsh" + std::to_string(o) + " skipped: needs " + std::to_string(HshTerms(o)) +
                                " lights inside the cone, there are " + std::to_string(inside.size()));
    // The paper's eq. 3: plain HSH order 2 blended linearly to Lambert beyond the sampled region.
    if (size_t(HshTerms(2)) <= inside.size())
        models.push_back({"paper", 2, RelightMode::Relit});
    models.push_back({"lambert", 0, RelightMode::Lambert});
    models.push_back({"blend", 0, RelightMode::Relit});
    for (const Model& m : models)
        res.models.push_back(m.name);

    ScratchFolder scratch;
    const LightSet all_in = SubsetLights(set, inside), train_set = SubsetLights(set, train);
    const LightSet out_set = SubsetLights(set, outside), held_set = SubsetLights(set, held);
    size_t step = 0;
    const size_t steps = models.size() * 2;
    for (const Model& m : models) {
        std::vector<ZenithBin> bins = SplitBins(opt.fit_below_deg);
        FitOptions fo;
        fo.order = m.order;
        fo.lambda = m.order ? 0.0 : -1.0;  // plain least squares for hshN; the default fit otherwise
        fo.encoding = opt.encoding;
        fo.decode = opt.decode;
        fo.blend_width_deg = opt.blend_width_deg;
        fo.force = true;
        fo.layout = opt.layout;
        if (m.order == 0 && opt.lambert_prior >= 0.0)
            fo.lambert_prior = opt.lambert_prior;
        if (m.order != 0)
            fo.lambert_prior = 0.0;  // plain HSH
        fo.shadows = m.name == "blend" && opt.shadows;  // the references are the paper's models, without cast shadows
        // Beyond the cone: the model fitted to every light inside it.
        if (!outside.empty()) {
            const std::string f = (scratch.path / (m.name + "_all.rexr")).string();
            const FitReport rep = FitCapture(all_in, fo, f);
            if (m.name == "blend")
                res.blend_order = rep.order;
            RexrReader r(f);
            std::vector<ZenithBin> ob{{opt.fit_below_deg, 90.0}};
            EvaluateRelit(r, out_set, m.mode, opt.encoding, bins, nullptr, opt.decode.get());
            EvaluateRelit(r, out_set, m.mode, opt.encoding, ob, nullptr, opt.decode.get());
            res.overall.push_back({m.name, opt.fit_below_deg, 90.0, ob[0].lights, ob[0].Rmse()});
        }
        if (progress)
            progress(++step, steps);
        // Inside the cone: the model fitted without the held-out lights, tested on them.
        if (!held.empty()) {
            if (size_t(HshTerms(std::max(m.order, 1))) > train.size()) {
                res.notes.push_back(m.name + ": too few lights left after holding out " + std::to_string(held.size()) +
                                    " for the interpolation bins");
            } else {
                const std::string f = (scratch.path / (m.name + "_train.rexr")).string();
                FitCapture(train_set, fo, f);
                RexrReader r(f);
                EvaluateRelit(r, held_set, m.mode, opt.encoding, bins, nullptr, opt.decode.get());
            }
        }
        if (progress)
            progress(++step, steps);
        for (const ZenithBin& b : bins)
            if (b.lights)
                res.rows.push_back({m.name, b.lo, b.hi, b.lights, b.Rmse()});
    }
    return res;
}

}  // namespace screenlit
