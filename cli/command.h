// SPDX-License-Identifier: MIT
// screenlit CLI — every subcommand has the same shape: a Setup function that adds its
// options to its CLI11 subcommand and returns the function that runs it. Errors are
// thrown as screenlit::Error and reported once, by main().
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>

#include "screenlit/parse.h"

namespace screenlit::cli {

using RunFn = std::function<int()>;

/// A whole `screenlit` command line (argv[0] the program), parsed and run as main() runs it:
/// errors printed as one line, the exit status returned. A local worker runs its jobs with it.
int RunScreenlit(int argc, char** argv);

RunFn SetupPlan(CLI::App& cmd);
RunFn SetupSimulate(CLI::App& cmd);
RunFn SetupFit(CLI::App& cmd);
RunFn SetupRelight(CLI::App& cmd);
RunFn SetupEval(CLI::App& cmd);
RunFn SetupInfo(CLI::App& cmd);
RunFn SetupBench(CLI::App& cmd);
RunFn SetupStudy(CLI::App& cmd);
RunFn SetupGraycard(CLI::App& cmd);
RunFn SetupAdapt(CLI::App& cmd);
RunFn SetupConvert(CLI::App& cmd);
RunFn SetupCapture(CLI::App& cmd);
RunFn SetupView(CLI::App& cmd);
RunFn SetupPublish(CLI::App& cmd);
RunFn SetupShape(CLI::App& cmd);
RunFn SetupBatch(CLI::App& cmd);
RunFn SetupLights(CLI::App& cmd);
RunFn SetupCalibrate(CLI::App& cmd);

}  // namespace screenlit::cli
