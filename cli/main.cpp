// SPDX-License-Identifier: MIT
// screenlit — the command-line tool: `screenlit <command> [options]`.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <map>

#include "command.h"
#include "screenlit/error.h"
#include "screenlit/staged_output.h"

#ifndef SCREENLIT_VERSION
#define SCREENLIT_VERSION "0.0.0"
#endif


namespace {

struct CommandEntry {
    const char* name;
    const char* summary;
    screenlit::cli::RunFn (*setup)(CLI::App&);
};

const CommandEntry kCommands[] = {
    {"plan", "plan a monitor capture: patterns, capture.json, lights.lp", screenlit::cli::SetupPlan},
    {"simulate", "render a monitor capture (or a distant-light truth image) of a synthetic scene",
     screenlit::cli::SetupSimulate},
    {"lights", "light directions (and positions) from glossy spheres in the photos: an .lp for highlight RTI",
     screenlit::cli::SetupLights},
    {"calibrate", "a monitor rig's poses and the camera's field width fitted to a glossy sphere's highlights",
     screenlit::cli::SetupCalibrate},
    {"fit", "fit HSH + photometric stereo to a capture and write a relightable EXR (.rexr)", screenlit::cli::SetupFit},
    {"relight", "render a .rexr (or .rti, .ptm, relight web folder) under a light direction", screenlit::cli::SetupRelight},
    {"view", "an interactive relighting viewer in the browser (every mode, zoom, snapshot) for any relightable",
     screenlit::cli::SetupView},
    {"publish", "a static web site (the viewer's page, relit in the browser from tiles) for any relightable",
     screenlit::cli::SetupPublish},
    {"eval", "RMSE of a .rexr's relit images against held-out photos", screenlit::cli::SetupEval},
    {"info", "describe a .rexr, .rti, .ptm or relight web folder", screenlit::cli::SetupInfo},
    {"convert", "convert among .rexr, .rti, .ptm and relight's web format", screenlit::cli::SetupConvert},
    {"export", "a PBR texture set (base colour, metallic, roughness, specular, normal maps) and a glTF material",
     screenlit::cli::SetupExport},
    {"study", "the extrapolation study: fit within a cone, RMSE per zenith bin per model", screenlit::cli::SetupStudy},
    {"graycard", "white balance from a gray card: an OCIO config with a calibrated capture colour space",
     screenlit::cli::SetupGraycard},
    {"capture", "capture from a web page: patterns on this screen, a webcam (or a tethered camera), then the fit",
     screenlit::cli::SetupCapture},
    {"adapt", "adaptive capture: fit, measure, add smaller patches and a higher order until good enough",
     screenlit::cli::SetupAdapt},
    {"shape", "height map (and mesh) from a relightable's normals", screenlit::cli::SetupShape},
    {"batch", "fit many captures (a folder of outputs, resumable) here or on a Slurm cluster",
     screenlit::cli::SetupBatch},
    {"bench", "fit and decode times, bytes per pixel, the compact layout's error, relit reads through the OIIO plugin",
     screenlit::cli::SetupBench},
};

}  // namespace

int screenlit::cli::RunScreenlit(int argc, char** argv) {
    CLI::App app{"screenlit — relightable images captured with computer monitors"};
    app.name("screenlit");
    app.set_version_flag("--version", std::string("screenlit ") + SCREENLIT_VERSION);
    app.require_subcommand(1);
    std::map<CLI::App*, screenlit::cli::RunFn> runs;
    std::vector<std::string> names;
    for (const CommandEntry& c : kCommands) {
        CLI::App* sub = app.add_subcommand(c.name, c.summary);
        runs[sub] = c.setup(*sub);
        names.push_back(c.name);
    }
    // No command, or one that does not exist: say so, and which there are (CLI11 would say
    // "A subcommand is required" to both).
    std::string list;
    for (const std::string& n : names)
        list += (list.empty() ? "" : ", ") + n;
    if (argc < 2) {
        std::cerr << "screenlit: error: give a command: " << list << " (see screenlit --help)" << std::endl;
        return 2;
    }
    if (argv[1][0] != '-' && std::find(names.begin(), names.end(), argv[1]) == names.end()) {
        const std::string near = NearestName(argv[1], names);
        std::cerr << "screenlit: error: unknown command '" << argv[1] << "'"
                  << (near.empty() ? "" : "; did you mean '" + near + "'?") << " (commands: " << list
                  << "; see screenlit --help)" << std::endl;
        return 2;
    }
    // Where a usage error sends the user: the help of the command being read.
    auto help_of = [&app] {
        const auto subs = app.get_subcommands();
        return subs.empty() ? std::string("screenlit --help") : "screenlit " + subs.front()->get_name() + " --help";
    };
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        std::cerr << "screenlit: error: " << e.what() << " (see " << help_of() << ")" << std::endl;
        return 2;
    }
    for (auto& [sub, run] : runs) {
        if (!sub->parsed())
            continue;
        try {
            return run();
        } catch (const UsageError& e) {
            std::cerr << "screenlit: error: " << e.what() << " (see " << help_of() << ")" << std::endl;
            return 2;
        } catch (const screenlit::Error& e) {
            std::cerr << "screenlit: error: " << screenlit::WithFinalNames(e.what()) << std::endl;
            return 1;
        } catch (const std::exception& e) {
            std::cerr << "screenlit: error: " << sub->get_name() << ": " << screenlit::WithFinalNames(e.what())
                      << std::endl;
            return 1;
        }
    }
    return 1;
}

int main(int argc, char** argv) {
    // An interrupted run removes its temporaries; a file-size limit is an error, not a kill.
    screenlit::InstallTemporaryCleanup();
    return screenlit::cli::RunScreenlit(argc, argv);
}
