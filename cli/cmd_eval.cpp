// SPDX-License-Identifier: MIT
// screenlit eval IN.rexr TEST.lp [--mode M] [--csv F] [--plot F.png]
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>

#include "colour_args.h"
#include "command.h"
#include "screenlit/ocio.h"
#include "progress_bar.h"
#include "screenlit/error.h"
#include "screenlit/rti_formats.h"
#include "screenlit/evaluate.h"
#include "screenlit/plot.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct EvalArgs {
    std::string input, test, csv, plot, mode = "relit", colorspace, ocio_config;
    bool force = false, uncensored = false;
};

int RunEval(const EvalArgs& a) {
    const RelightMode mode = AsUsage([&] { return ParseRelightMode(a.mode); });
    const std::unique_ptr<RelightableReader> source = OpenRelightable(a.input);
    RelightableReader& reader = *source;
    CheckRelightMode(reader.Header(), mode, a.input);
    const LightSet set = ReadLightSet(a.test);
    for (const std::string& out : {a.csv, a.plot})
        if (!out.empty()) {
            RefuseToOverwriteInput(out, {a.input, a.test});
            if (!a.force && std::ifstream(out))
                throw Error(out + ": already exists (use --force to replace it)");
        }
    std::vector<ZenithBin> bins = DecadeBins();
    double rmse;
    EvalOptions eo;
    eo.censor = !a.uncensored;
    {
        ProgressBar bar("eval");
        const auto decode = MakeInputDecode(a.ocio_config, a.colorspace, set);
        rmse = EvaluateRelit(reader, set, mode, decode ? InputEncoding::Auto : ParseInputEncoding(a.colorspace), bins,
                             bar.Fn(), decode.get(), &eo);
    }
    if (eo.clipped > 0)
        std::printf("clipped: %.2f %% of the photos' values are at their clip level; %s\n",
                    100.0 * double(eo.clipped) / double(std::max<size_t>(1, eo.values)),
                    eo.censor ? "a relit value above one is no error (--uncensored: compared as any other)"
                              : "compared as any other value (--uncensored)");
    std::printf("%-12s %6s %8s\n", "zenith", "lights", "rmse");
    std::string csv = "model,zenith_min,zenith_max,count,rmse\n";
    PlotSeries series{RelightModeName(mode), {}, {}};
    for (const ZenithBin& b : bins) {
        if (!b.lights)
            continue;
        std::printf("%3.0f-%-3.0f deg  %6zu %8.3f\n", b.lo, b.hi, b.lights, b.Rmse());
        char line[128];
        std::snprintf(line, sizeof line, "%s,%g,%g,%zu,%.4f\n", RelightModeName(mode), b.lo, b.hi, b.lights, b.Rmse());
        csv += line;
        series.x.push_back(0.5 * (b.lo + b.hi));
        series.y.push_back(b.Rmse());
    }
    if (!a.csv.empty())
        WriteTextFile(a.csv, csv);
    if (!a.plot.empty()) {
        PlotSpec ps;
        ps.title = "RMSE against held-out photos: " + a.input;
        ps.xlabel = "light zenith angle (degrees)";
        ps.ylabel = "RMSE (0-255, linear)";
        WriteLinePlot(a.plot, ps, {series});
    }
    std::printf("rmse %.4f\n", rmse);
    return 0;
}

}  // namespace

RunFn SetupEval(CLI::App& cmd) {
    auto a = std::make_shared<EvalArgs>();
    cmd.add_option("input", a->input, "a relightable: .rexr, .rti, .ptm or a relight web folder")->required();
    cmd.add_option("test", a->test, "held-out photos: an .lp or capture.json")->required();
    cmd.add_option("--mode", a->mode, "relight mode to evaluate")->capture_default_str();
    cmd.add_flag("--uncensored", a->uncensored,
                 "compare the photos' clipped values as any other (default: a relit value above a clipped one, which "
                 "the camera could not record, is no error)");
    AddColourOptions(cmd, a->colorspace, a->ocio_config, "a capture.json's calibration, else 8/16-bit sRGB, float linear");
    cmd.add_option("--csv", a->csv, "also write the per-bin table as CSV");
    cmd.add_option("--plot", a->plot, "also draw RMSE against zenith angle (PNG)");
    cmd.add_flag("--force", a->force, "replace existing CSV/plot files");
    return [a] { return RunEval(*a); };
}

}  // namespace screenlit::cli
