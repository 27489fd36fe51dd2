// SPDX-License-Identifier: MIT
// screenlit plan --config CFG.json --out DIR
#include <algorithm>
#include <cstdio>
#include <memory>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/capture_plan.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct PlanArgs {
    std::string config, out;
    bool force = false;
};

int RunPlan(const PlanArgs& a) {
    CaptureConfig cfg = LoadCaptureConfig(a.config);
    CapturePlan plan = MakePlan(cfg);
    RefuseToOverwriteInput(a.out, {a.config});
    StagedDir dir(a.out, a.force);
    {
        ProgressBar bar("patterns");
        WritePlanFiles(plan, dir.Path(), true, bar.Fn());
    }
    dir.Commit();
    double zmax = 0;
    for (const Shot& s : plan.shots)
        zmax = std::max(zmax, ZenithDeg(s.direction));
    std::printf("planned %zu shots%s on %zu monitor(s); light zenith up to %.1f deg\n", plan.shots.size(),
                plan.black_file.empty() ? "" : " + a black frame", cfg.monitors.size(), zmax);
    std::printf("wrote %s/{patterns/, capture.json, lights.lp}\n", a.out.c_str());
    return 0;
}

}  // namespace

RunFn SetupPlan(CLI::App& cmd) {
    auto a = std::make_shared<PlanArgs>();
    cmd.add_option("--config", a->config, "capture configuration (JSON; see docs/capture.md)")->required();
    cmd.add_option("--out", a->out, "output folder (created; must not exist unless --force)")->required();
    cmd.add_flag("--force", a->force, "replace an existing output folder");
    return [a] { return RunPlan(*a); };
}

}  // namespace screenlit::cli
