// SPDX-License-Identifier: MIT
// screenlit convert IN -o OUT [--encoding srgb|linear] [--order N] [--layout compact|full] [--tiles deepzoom]
//                   [--ptm-format rgb|lrgb|jpeg-lrgb] [--quality Q] [--max-error E] [--force]
#include <cstdio>
#include <filesystem>
#include <memory>

#include "command.h"
#include "screenlit/convert.h"
#include "screenlit/error.h"

namespace screenlit::cli {

RunFn SetupConvert(CLI::App& cmd) {
    struct Args {
        std::string input, output, encoding, layout = "compact", ptm_format = "rgb";
        int order = 0, quality = 95, max_error = 16;
        bool force = false;
        std::string tiles;
    };
    auto a = std::make_shared<Args>();
    cmd.add_option("input", a->input, "a .rexr, .rti, .ptm or relight web folder")->required();
    cmd.add_option("-o,--output", a->output, "OUT.rexr, OUT.rti, OUT.ptm, or a folder (relight's web format)")
        ->required();
    cmd.add_option("--encoding", a->encoding,
                   "values of the output: srgb (display-encoded, what RTI viewers expect; default for "
                   ".rti/.ptm/web) or linear (default for .rexr: the source's own)");
    cmd.add_option("--order", a->order, "HSH order of the output (default: the source's; .rti up to 3, web up to 2)");
    cmd.add_option("--layout", a->layout, "layout of a .rexr output (as fit --layout)")
        ->check(CLI::IsMember({"compact", "full"}))
        ->capture_default_str();
    CLI::Option* ptm_opts[3];
    ptm_opts[0] = cmd.add_option("--ptm-format", a->ptm_format,
                   "layout of a .ptm output: rgb (a0..a5 per channel), lrgb (luminance coefficients and a "
                   "per-pixel colour) or jpeg-lrgb (the LRGB planes JPEG-compressed)")
        ->check(CLI::IsMember({"rgb", "lrgb", "jpeg-lrgb"}))
        ->capture_default_str();
    ptm_opts[1] = cmd.add_option("--quality", a->quality, "JPEG quality of a jpeg-lrgb .ptm")
        ->check(CLI::Range(1, 100))
        ->capture_default_str();
    ptm_opts[2] = cmd.add_option("--max-error", a->max_error,
                   "jpeg-lrgb: pixels a plane's JPEG gets more than this many levels (of 255) wrong are stored "
                   "exactly (overflow records); 0 = lossless")
        ->check(CLI::Range(0, 255))
        ->capture_default_str();
    CLI::Option* tiles = cmd.add_option("--tiles", a->tiles,
                   "web output: also tile each plane for web viewers (deepzoom: plane_N.dzi + plane_N_files/, "
                   "openlime's and relight's deepzoom layout)")
        ->check(CLI::IsMember({"deepzoom"}));
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a, ptm_opts, tiles] {
        if (tiles->count() && OutputFormatFor(a->output) != RelightableFormat::RelightWeb)
            throw UsageError("--tiles: applies to a relight web folder output, not " + a->output);
        // A .ptm's options given for another output are a mistake, not something to ignore.
        for (const CLI::Option* opt : ptm_opts)
            if (opt->count() && OutputFormatFor(a->output) != RelightableFormat::Ptm)
                throw UsageError(opt->get_name() + ": applies to a .ptm output, not " + a->output);
        if ((ptm_opts[1]->count() || ptm_opts[2]->count()) && a->ptm_format != "jpeg-lrgb")
            throw UsageError((ptm_opts[1]->count() ? ptm_opts[1] : ptm_opts[2])->get_name() +
                        ": applies to --ptm-format jpeg-lrgb");
        ConvertOptions o;
        o.encoding = a->encoding;
        o.order = a->order;
        o.force = a->force;
        o.layout = a->layout;
        o.deepzoom = a->tiles == "deepzoom";
        o.ptm.format = a->ptm_format;
        o.ptm.quality = a->quality;
        o.ptm.max_error = a->max_error;
        const ConvertReport r = Convert(a->input, a->output, o);
        std::printf("wrote %s (%s, %d terms per channel, %s)\n", a->output.c_str(), RelightableFormatName(r.to),
                    r.out_terms, r.out_encoding.c_str());
        if (r.kept_basis)
            std::printf("  relight's tabulated light basis kept, coefficients copied exactly from %s (%d terms, %s); "
                        "full layout (the compact layout holds HSH: --order N refits into it)\n",
                        RelightableFormatName(r.from), r.in_terms, r.in_encoding.c_str());
        else if (r.exact)
            std::printf("  coefficients copied exactly from %s (%d terms, %s)\n", RelightableFormatName(r.from),
                        r.in_terms, r.in_encoding.c_str());
        else
            std::printf("  refitted from %s (%d terms, %s) over %d light directions: rmse %.3f inside the sampled "
                        "region (%d directions), %.3f over all (0-255%s)\n",
                        RelightableFormatName(r.from), r.in_terms, r.in_encoding.c_str(), r.refit_directions,
                        r.refit_rmse_inside, r.refit_inside_directions, r.refit_rmse,
                        r.out_encoding == "srgb" ? ", as displayed" : "");
        if (r.components)
            std::printf("  compact layout: %d components; the encoding adds a relit RMSE of %.3f over the sampled "
                        "region (0-255)\n",
                        r.components, r.compact_rmse_added);
        else if (!r.layout.empty())
            std::printf("  %s layout\n", r.layout.c_str());
        if (r.quant.values)
            std::printf("  quantised to 8 bits: %llu of %llu coefficients clipped, largest step %.5f\n",
                        (unsigned long long)r.quant.clipped, (unsigned long long)r.quant.values, r.quant.max_step);
        if (r.quant.lrgb_rmse >= 0.0)
            std::printf("  luminance x colour (LRGB) adds a relit RMSE of %.3f against per-channel coefficients "
                        "(0-255)\n",
                        r.quant.lrgb_rmse);
        if (r.quant.jpeg_rmse >= 0.0) {
            std::error_code ec;
            const double bytes = double(std::filesystem::file_size(a->output, ec));
            std::printf("  JPEG planes at quality %d: %.0f bytes (%.2f bytes/pixel, %.1f%% of the raw LRGB PTM), "
                        "relit RMSE %.3f against the raw LRGB PTM (0-255); %llu overflow records\n",
                        a->quality, bytes, bytes / (double(r.width) * r.height),
                        100.0 * bytes / (9.0 * double(r.width) * r.height), r.quant.jpeg_rmse,
                        (unsigned long long)r.quant.overflow_records);
        }
        return 0;
    };
}

}  // namespace screenlit::cli
