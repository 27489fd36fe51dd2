// SPDX-License-Identifier: MIT
// screenlit CLI — every subcommand has the same shape: a Setup function that adds its
// options to its CLI11 subcommand and returns the function that runs it. Errors are
// thrown as screenlit::Error and reported once, by main().
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>

#include "screenlit/error.h"
#include "screenlit/parse.h"

namespace screenlit::cli {

using RunFn = std::function<int()>;

/// A command line that cannot run as given (an option missing, contradicting another, or a value
/// out of range): main() prints `screenlit: error: … (see screenlit CMD --help)` and exits 2.
/// Everything else that fails is a screenlit::Error: exit 1.
class UsageError : public Error {
public:
    using Error::Error;
};

/// Runs `parse` (the parse of a value the user typed), a screenlit::Error from it becoming a
/// UsageError: `Vec3 l = AsUsage([&] { return ParseLightDirection(text, "--light"); });`
template <class F>
auto AsUsage(F&& parse) -> decltype(parse()) {
    try {
        return parse();
    } catch (const UsageError&) {
        throw;
    } catch (const Error& e) {
        throw UsageError(e.what());
    }
}

/// CLI11 checks of typed values (a failure is a usage error naming the option): a light direction
/// above the surface ("x,y,z"); an HSH order 1..kMaxHshOrder or "auto".
CLI::Validator LightDirectionCheck();
CLI::Validator HshOrderCheck();
/// An HSH order as typed: 0 for "auto", else 1..kMaxHshOrder; a UsageError otherwise (what
/// HshOrderCheck runs).
int ParseHshOrder(const std::string& text);

/// The known command nearest to a mistyped one (edit distance at most 2), or "".
std::string NearestName(const std::string& typed, const std::vector<std::string>& names);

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
RunFn SetupExport(CLI::App& cmd);
RunFn SetupCapture(CLI::App& cmd);
RunFn SetupView(CLI::App& cmd);
RunFn SetupPublish(CLI::App& cmd);
RunFn SetupShape(CLI::App& cmd);
RunFn SetupBatch(CLI::App& cmd);
RunFn SetupLights(CLI::App& cmd);
RunFn SetupCalibrate(CLI::App& cmd);

}  // namespace screenlit::cli
