// SPDX-License-Identifier: MIT
// libFuzzer targets for the RTI ecosystem's readers (one binary per reader, chosen by
// SCREENLIT_FUZZ_READER at compile time): bytes in, either a clean screenlit::Error or a
// readable image whose every band decodes. Built by `make fuzz` with clang,
// -fsanitize=fuzzer,address,undefined.
#include <OpenImageIO/imageio.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "screenlit/error.h"
#include "screenlit/relight.h"
#include "screenlit/rti_formats.h"

namespace {

void Exercise(screenlit::RelightableReader& r) {
    const screenlit::RexrHeader& h = r.Header();
    screenlit::RexrBand band;
    std::vector<float> rgb;
    for (int y0 = 0; y0 < h.height; y0 += 64) {
        const int rows = std::min(64, h.height - y0);
        r.ReadBand(y0, rows, band);
        rgb.resize(band.Pixels() * 3);
        screenlit::RelightBand(h, band, screenlit::Vec3(0.3, -0.2, 0.93), screenlit::RelightMode::Relit, 1.0, rgb.data());
    }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
    OIIO::attribute("threads", 1);  // deterministic, and the fuzzer's own process is the unit
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    try {
#if SCREENLIT_FUZZ_READER == 1
        auto r = screenlit::ParseRtiBytes(std::vector<uint8_t>(data, data + size), "fuzz.rti");
        Exercise(*r);
#elif SCREENLIT_FUZZ_READER == 2
        auto r = screenlit::ParsePtmBytes(std::vector<uint8_t>(data, data + size), "fuzz.ptm");
        Exercise(*r);
#else
        // relight web: the bytes are info.json, beside two fixed 8x4 planes (plane_0/1.jpg)
        // written once; the JSON decides everything else.
        static const std::string dir = [] {
            const std::string d = "/tmp/screenlit-fuzz-web-" + std::to_string(getpid());
            std::filesystem::create_directories(d);
            const char* seeds = std::getenv("SCREENLIT_FUZZ_WEB_PLANES");
            for (int i = 0; i < 9 && seeds; ++i) {
                const std::string from = std::string(seeds) + "/plane_" + std::to_string(i) + ".jpg";
                if (std::filesystem::exists(from))
                    std::filesystem::copy_file(from, d + "/plane_" + std::to_string(i) + ".jpg",
                                               std::filesystem::copy_options::overwrite_existing);
            }
            return d;
        }();
        {
            std::ofstream out(dir + "/info.json", std::ios::binary | std::ios::trunc);
            out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
        }
        auto r = screenlit::OpenRelightable(dir);
        Exercise(*r);
#endif
    } catch (const screenlit::Error&) {
        // the expected outcome for bad input
    }
    return 0;
}
