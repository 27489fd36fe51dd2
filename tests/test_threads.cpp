// SPDX-License-Identifier: MIT
// The plugin inside a multi-threaded host: 8 threads read relit, normal and sweep subimages of
// several REST-named views of one .rexr through a shared OIIO ImageCache small enough to evict
// tiles while others read them; every pixel must equal a single-threaded ImageInput read. Then
// the viewer's pyramid: the model read on one thread while four others ask for views (the
// preview, or "loading", until it is in), every view after it equal to a serial render.
// Built into the normal suite and, by `make tsan`, under ThreadSanitizer.
//   usage: test_threads PLUGIN_DIR SCRATCH_DIR
#include <OpenImageIO/imagecache.h>
#include <OpenImageIO/imageio.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "screenlit/error.h"
#include "screenlit/relight.h"
#include "screenlit/rexr.h"
#include "screenlit/rti_formats.h"
#include "screenlit/view_pyramid.h"
#include "smooth_rexr.h"

namespace {

using namespace screenlit;

int g_failures = 0;

void Check(bool ok, const std::string& what) {
    std::printf("%s: %s\n", ok ? "ok" : "FAIL", what.c_str());
    if (!ok)
        ++g_failures;
}

struct View {
    std::string name;
    int subimage;
    std::vector<float> pixels;  // single-threaded truth, all channels
    int width = 0, height = 0, channels = 0;
};

}  // namespace

int main(int argc, char** argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: test_threads PLUGIN_DIR SCRATCH_DIR\n");
        return 2;
    }
    OIIO::attribute("plugin_searchpath", std::string(argv[1]));
    const std::string dir = argv[2];
    std::filesystem::create_directories(dir);
    const std::string file = dir + "/threads.rexr";
    WriteSmoothRexr(file, 320, 256, 3);  // 5 x 4 ImageCache tiles of 64 x 64, partial edge tiles

    // Views: the default light, three REST lights (one outside the sampled cone: the blend),
    // and subimages 1 (sweep), 17 (normal), 18 (albedo) of the default with every view asked for.
    std::vector<View> views = {{file, 0, {}},
                               {file + "?light=0.3,0.2,0.93", 0, {}},
                               {file + "?light=-0.8,0.1,0.4&intensity=1.5", 0, {}},
                               {file + "?light=0,0,1&mode=normal", 0, {}},
                               {file + "?light=0.3,0.2,0.93&mode=specular&ks=0.5", 0, {}},  // whole-image modes
                               {file + "?light=-0.2,0.3,0.9&mode=image-unsharp&gain=2", 0, {}},
                               {file + "?views=all", 1, {}},
                               {file + "?views=all", 17, {}},
                               {file + "?views=all", 18, {}}};
    for (View& v : views) {
        auto in = OIIO::ImageInput::open(v.name);
        if (!in) {
            std::fprintf(stderr, "FAIL: %s: %s\n", v.name.c_str(), OIIO::geterror().c_str());
            return 1;
        }
        if (!in->seek_subimage(v.subimage, 0)) {
            std::fprintf(stderr, "FAIL: %s: no subimage %d: %s\n", v.name.c_str(), v.subimage, in->geterror().c_str());
            return 1;
        }
        const OIIO::ImageSpec& s = in->spec();
        v.width = s.width;
        v.height = s.height;
        v.channels = s.nchannels;
        v.pixels.resize(size_t(s.width) * s.height * s.nchannels);
        if (!in->read_image(v.subimage, 0, 0, s.nchannels, OIIO::TypeDesc::FLOAT, v.pixels.data())) {
            std::fprintf(stderr, "FAIL: %s: %s\n", v.name.c_str(), in->geterror().c_str());
            return 1;
        }
    }
    Check(views[0].width == 320 && views[0].height == 256 && views[0].channels == 3, "views read serially, 320x256 RGB");

    // One shared cache, 64x64 autotiles, 2 MB: far less than the 7 views' 6.9 MB, so tiles
    // are evicted and re-read (the plugin's band cache re-seeks) while other threads read.
    OIIO::ImageCache* cache = OIIO::ImageCache::create(false);
    cache->attribute("max_memory_MB", 2.0f);
    cache->attribute("autotile", 64);
    cache->attribute("autoscanline", 0);
    std::atomic<int> mismatches{0}, errors{0};
    std::atomic<long> pixels_read{0};
    constexpr int kThreads = 8, kRegions = 30;
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t)
        threads.emplace_back([&, t] {
            std::mt19937 rng(1234u + unsigned(t));
            std::vector<float> buf;
            for (int k = 0; k < kRegions; ++k) {
                const View& v = views[rng() % views.size()];
                const int x0 = int(rng() % unsigned(v.width)), y0 = int(rng() % unsigned(v.height));
                const int x1 = std::min(v.width, x0 + 1 + int(rng() % 200u));
                const int y1 = std::min(v.height, y0 + 1 + int(rng() % 200u));
                buf.assign(size_t(x1 - x0) * (y1 - y0) * v.channels, -1.0f);
                if (!cache->get_pixels(OIIO::ustring(v.name), v.subimage, 0, x0, x1, y0, y1, 0, 1, 0, v.channels,
                                       OIIO::TypeDesc::FLOAT, buf.data())) {
                    ++errors;
                    std::fprintf(stderr, "get_pixels %s: %s\n", v.name.c_str(), cache->geterror().c_str());
                    continue;
                }
                for (int y = y0; y < y1; ++y)
                    if (std::memcmp(&buf[size_t(y - y0) * (x1 - x0) * v.channels],
                                    &v.pixels[(size_t(y) * v.width + x0) * v.channels],
                                    sizeof(float) * size_t(x1 - x0) * v.channels) != 0)
                        ++mismatches;
                pixels_read += long(x1 - x0) * (y1 - y0);
            }
        });
    for (auto& th : threads)
        th.join();
    OIIO::ImageCache::destroy(cache);
    std::printf("%d threads x %d regions: %ld pixels read from %zu views\n", kThreads, kRegions,
                long(pixels_read), views.size());
    Check(errors == 0, "no read failed (" + std::to_string(errors) + " errors)");
    Check(mismatches == 0, "every row equals the serial read (" + std::to_string(mismatches) + " rows differ)");

    // The viewer: the overview, then Load on a thread, views asked meanwhile (from the overview)
    // and after. A file wide enough to have an overview (level 2: 350 × 60).
    {
        const std::string wide = dir + "/wide.rexr";
        WriteSmoothRexr(wide, 1400, 240, 3);
        ViewPyramid pyramid(OpenRelightable(wide), wide, 64u << 20);
        const RexrHeader& h = pyramid.Header();
        auto request = [&](int k) {
            ViewRequest r;
            r.x0 = -7.0 * k;
            r.y0 = 3.0 * k;
            r.scale = k % 2 ? 1.0 : 2.5;
            r.out_w = 120 + k;
            r.out_h = 90;
            r.light = k % 3 ? Normalize(Vec3(0.1 * k, 0.2, 1.0)) : h.default_light;
            r.mode = k % 4 == 3 ? RelightMode::Specular : RelightMode::Relit;
            return r;
        };
        std::atomic<int> before{0}, loading{0}, bad{0};
        std::thread loader([&] {
            pyramid.LoadOverview();
            pyramid.Load();
        });
        std::vector<std::thread> viewers;
        std::vector<std::vector<ViewPixels>> seen(4);
        for (int t = 0; t < 4; ++t)
            viewers.emplace_back([&, t] {
                // Until the model is in (a millisecond apart), then 40 more.
                for (int k = 0, after = 0; after < 40; ++k) {
                    const bool done = pyramid.Loaded();
                    if (done)
                        ++after;
                    else
                        std::this_thread::sleep_for(std::chrono::milliseconds(1));
                    try {
                        ViewPixels px = pyramid.Render(request(k % 40));
                        if (!done && px.provisional)
                            ++before;
                        if (done)
                            seen[size_t(t)].push_back(std::move(px));
                    } catch (const Error& e) {
                        if (std::string(e.what()).find("loading") != std::string::npos)
                            ++loading;
                        else
                            ++bad;
                    }
                }
            });
        loader.join();
        for (auto& th : viewers)
            th.join();
        // After the load, every view equals the same view rendered alone.
        int differ = 0, compared = 0;
        for (int t = 0; t < 4; ++t)
            for (const ViewPixels& px : seen[size_t(t)]) {
                int k = 0;
                while (k < 40 && request(k).out_w != px.width)
                    ++k;
                const ViewPixels again = pyramid.Render(request(k));
                differ += again.rgba != px.rgba;
                ++compared;
            }
        std::printf("viewer: %d views from the overview, %d 'loading' answers while the model loaded; %d after it\n",
                    int(before), int(loading), compared);
        Check(bad == 0, "viewer: no view failed otherwise (" + std::to_string(int(bad)) + ")");
        Check(pyramid.Loaded() && differ == 0, "viewer: views rendered during others equal serial renders (" +
                                                   std::to_string(differ) + " of " + std::to_string(compared) + " differ)");
    }
    std::filesystem::remove_all(dir);
    return g_failures == 0 ? 0 : 1;
}
