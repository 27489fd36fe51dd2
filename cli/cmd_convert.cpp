// SPDX-License-Identifier: MIT
// screenlit convert IN -o OUT [--encoding srgb|linear] [--order N] [--layout compact|full] [--force]
#include <cstdio>
#include <memory>

#include "command.h"
#include "screenlit/convert.h"

namespace screenlit::cli {

RunFn SetupConvert(CLI::App& cmd) {
    struct Args {
        std::string input, output, encoding, layout = "compact";
        int order = 0;
        bool force = false;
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
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a] {
        ConvertOptions o;
        o.encoding = a->encoding;
        o.order = a->order;
        o.force = a->force;
        o.layout = a->layout;
        const ConvertReport r = Convert(a->input, a->output, o);
        std::printf("wrote %s (%s, %d terms per channel, %s)\n", a->output.c_str(), RelightableFormatName(r.to),
                    r.out_terms, r.out_encoding.c_str());
        if (r.exact)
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
        return 0;
    };
}

}  // namespace screenlit::cli
