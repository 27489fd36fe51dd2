// SPDX-License-Identifier: MIT
// screenlit study INPUT.lp --fit-below DEG [--csv F] [--plot F.png]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>

#include "colour_args.h"
#include "command.h"
#include "screenlit/ocio.h"
#include "progress_bar.h"
#include "screenlit/error.h"
#include "screenlit/plot.h"
#include "screenlit/staged_output.h"
#include "screenlit/study.h"

namespace screenlit::cli {

namespace {

struct StudyArgs {
    std::string input, csv, plot, colorspace, ocio_config, layout = "compact";
    double fit_below = 45.0, blend_width = 15.0, lambert_prior = -1.0;
    int max_order = 4;
    bool force = false, no_shadows = false;
};

int RunStudyCmd(const StudyArgs& a) {
    for (const std::string& out : {a.csv, a.plot})
        if (!out.empty()) {
            RefuseToOverwriteInput(out, {a.input});
            if (!a.force && std::ifstream(out))
                throw Error(out + ": already exists (use --force to replace it)");
        }
    const LightSet set = ReadLightSet(a.input);
    StudyOptions opt;
    opt.fit_below_deg = a.fit_below;
    opt.max_order = a.max_order;
    opt.decode = MakeInputDecode(a.ocio_config, a.colorspace, set);
    if (!opt.decode)
        opt.encoding = ParseInputEncoding(a.colorspace);
    opt.blend_width_deg = a.blend_width;
    opt.lambert_prior = a.lambert_prior;
    opt.layout = a.layout;
    opt.shadows = !a.no_shadows;
    StudyResult r;
    {
        ProgressBar bar("study");
        r = RunStudy(set, opt, bar.Fn());
    }
    std::printf("%zu lights within %g deg (fitted; every %dth held out for the interpolation bins), %zu beyond\n",
                r.inside, a.fit_below, opt.holdout_every, r.outside);
    std::printf("blend = the default relit mode: HSH order %d (auto) blended to Lambert over %g deg\n\n", r.blend_order,
                a.blend_width);
    // Table: one row per bin, one column per model.
    std::map<std::pair<double, double>, std::map<std::string, const StudyRow*>> table;
    std::map<std::pair<double, double>, size_t> counts;
    for (const StudyRow& row : r.rows) {
        table[{row.zenith_min, row.zenith_max}][row.model] = &row;
        counts[{row.zenith_min, row.zenith_max}] = row.count;
    }
    // Beyond the cone: the default (blend) against the better of the two references there,
    // the paper's eq. 3 blend and Lambert alone, in per cent (negative: the default is better).
    auto versus = [](const std::map<std::string, double>& v) -> std::string {
        auto b = v.find("blend"), p = v.find("paper"), l = v.find("lambert");
        if (b == v.end() || l == v.end())
            return "";
        const double ref = p == v.end() ? l->second : std::min(p->second, l->second);
        char s[64];
        std::snprintf(s, sizeof s, " %+7.1f%%", ref > 0.0 ? 100.0 * (b->second - ref) / ref : 0.0);
        return s;
    };
    std::printf("%-9s %6s", "zenith", "lights");
    for (const std::string& m : r.models)
        std::printf(" %8s", m.c_str());
    std::printf(" %8s\n", r.outside ? "vs ref" : "");
    for (const auto& [bin, cols] : table) {
        std::printf("%3g-%-3g   %6zu", bin.first, bin.second, counts[bin]);
        std::map<std::string, double> v;
        for (const std::string& m : r.models) {
            auto it = cols.find(m);
            if (it == cols.end()) {
                std::printf(" %8s", "-");
            } else {
                std::printf(" %8.3f", it->second->rmse);
                v[m] = it->second->rmse;
            }
        }
        const bool interp = bin.second <= a.fit_below + 1e-9;
        std::printf("%s%s\n", interp ? "" : versus(v).c_str(), interp ? "   (interpolation)" : "");
    }
    if (!r.overall.empty()) {
        std::printf("%-9s %6zu", (">" + std::to_string(int(a.fit_below))).c_str(), r.overall[0].count);
        std::map<std::string, double> v;
        for (const StudyRow& o : r.overall) {
            std::printf(" %8.3f", o.rmse);
            v[o.model] = o.rmse;
        }
        std::printf("%s   (all lights beyond the cone)\n", versus(v).c_str());
    }
    std::printf("\npaper = HSH order 2, least squares, blended to Lambert over the same width (the paper's eq. 3);\n"
                "vs ref = blend against the better of paper and lambert in that bin (negative: blend is better)\n");
    for (const std::string& n : r.notes)
        std::printf("note: %s\n", n.c_str());
    if (!a.csv.empty()) {
        std::string csv = "model,zenith_min,zenith_max,count,rmse\n";
        char line[160];
        for (const StudyRow& row : r.rows) {
            std::snprintf(line, sizeof line, "%s,%g,%g,%zu,%.4f\n", row.model.c_str(), row.zenith_min, row.zenith_max,
                          row.count, row.rmse);
            csv += line;
        }
        WriteTextFile(a.csv, csv);
    }
    if (!a.plot.empty()) {
        std::vector<PlotSeries> series;
        for (const std::string& m : r.models) {
            PlotSeries s{m, {}, {}};
            for (const StudyRow& row : r.rows)
                if (row.model == m) {
                    s.x.push_back(0.5 * (row.zenith_min + row.zenith_max));
                    s.y.push_back(row.rmse);
                }
            series.push_back(s);
        }
        PlotSpec ps;
        ps.title = "Fitted within " + std::to_string(int(a.fit_below)) + " deg of zenith: " + a.input;
        ps.xlabel = "light zenith angle (degrees)";
        ps.ylabel = "RMSE (0-255, linear)";
        ps.vlines = {a.fit_below};
        // Plain HSH beyond the cone reaches thousands: a log axis keeps the good models readable.
        double lo = 1e300, hi = 0;
        for (const StudyRow& row : r.rows)
            if (row.rmse > 0) {
                lo = std::min(lo, row.rmse);
                hi = std::max(hi, row.rmse);
            }
        ps.log_y = hi > 30 * lo;
        WriteLinePlot(a.plot, ps, series);
    }
    return 0;
}

}  // namespace

RunFn SetupStudy(CLI::App& cmd) {
    auto a = std::make_shared<StudyArgs>();
    cmd.add_option("input", a->input, "an .lp or capture.json with lights over (part of) the hemisphere")->required();
    cmd.add_option("--fit-below", a->fit_below, "fit the lights within this zenith angle (degrees)")->required();
    cmd.add_option("--max-order", a->max_order, "highest plain HSH order to compare")->check(CLI::Range(1, 5))
        ->capture_default_str();
    cmd.add_option("--blend-width", a->blend_width, "blend width of the default relit mode (degrees)")
        ->check(CLI::Range(0.0, 90.0))->capture_default_str();
    cmd.add_option("--lambert-prior", a->lambert_prior, "the blend model's pull towards Lambert (see fit; default auto)")
        ->check(CLI::Range(0.0, 10.0));
    AddColourOptions(cmd, a->colorspace, a->ocio_config, "a capture.json's calibration, else 8/16-bit sRGB, float linear");
    cmd.add_option("--layout", a->layout, "layout of the fitted models' files (as fit --layout)")
        ->check(CLI::IsMember({"compact", "full"}))
        ->capture_default_str();
    cmd.add_flag("--no-shadows", a->no_shadows, "the blend model without cast shadows (as fit --no-shadows)");
    cmd.add_option("--csv", a->csv, "write model,zenith_min,zenith_max,count,rmse");
    cmd.add_option("--plot", a->plot, "draw RMSE against zenith angle per model (PNG)");
    cmd.add_flag("--force", a->force, "replace existing CSV/plot files");
    return [a] { return RunStudyCmd(*a); };
}

}  // namespace screenlit::cli
