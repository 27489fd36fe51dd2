// SPDX-License-Identifier: MIT
// screenlit view FILE [--port P] [--open] [--memory-mb M]
//
// An interactive relighting viewer in the browser, on capture's local-server pattern
// (local_server.h: loopback, token). The file's header is checked before the URL is printed
// (a bad file is said in one line, nothing served); core's ViewPyramid reads its overview first, the
// model on a thread while the page is served; each view is relit on
// the server at the window's pixels by the same RelightRegion as `relight` and the plugin,
// and sent as raw RGBA (docs/viewer.md: why the server, what it costs).
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <thread>

#include "command.h"
#include "local_server.h"
#include "progress_bar.h"
#include "screenlit/annotations.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/render.h"
#include "screenlit/rti_formats.h"
#include "screenlit/staged_output.h"
#include "screenlit/view_pyramid.h"

namespace screenlit::cli {

namespace {

namespace fs = std::filesystem;

struct ViewArgs {
    std::string input, listen = "127.0.0.1";
    int port = 8643, memory_mb = 640;
    bool open = false;
};

// A view from the query: x0, y0, scale, w, h, light, mode, the mode's parameters, intensity.
// With prefix "b.": a comparison's other side, its light, mode and parameters as b.light, b.mode,
// b.NAME, the rest (the window and its position) the view's own.
ViewRequest ParseView(const httplib::Request& req, const RexrHeader& h, const std::string& prefix = "") {
    auto num = [&](const char* key, double def) {
        return req.has_param(key) ? ParseNumber(req.get_param_value(key), key) : def;
    };
    ViewRequest v;
    v.x0 = num("x0", 0);
    v.y0 = num("y0", 0);
    v.scale = num("scale", 1);
    const double w = num("w", 0), hh = num("h", 0);
    if (!(w >= 1 && w <= 8192 && hh >= 1 && hh <= 8192))
        throw Error("view size " + req.get_param_value("w") + "x" + req.get_param_value("h") +
                    ": outside 1-8192 a side and 3840x2160 pixels");
    v.out_w = int(w);
    v.out_h = int(hh);
    const std::string lk = prefix + "light", mk = prefix + "mode";
    v.light = CheckLightDirection(req.has_param(lk.c_str()) ? ParseVec3(req.get_param_value(lk.c_str()), lk.c_str())
                                                            : h.default_light,
                                  lk);
    v.mode = ParseRelightMode(req.has_param(mk.c_str()) ? req.get_param_value(mk.c_str()) : "relit");
    std::map<std::string, std::string> keys;
    for (const std::string& n : ModeParamNames(v.mode))
        if (req.has_param((prefix + n).c_str()))
            keys[n] = req.get_param_value((prefix + n).c_str());
    SetModeParams(v.params, v.mode, keys, prefix.empty() ? "view" : "view's B side");
    v.intensity = num("intensity", 1.0);
    if (!(v.intensity >= 0 && v.intensity <= 1e6))
        throw Error("intensity: outside 0-1e6");
    CheckViewRequest(v);
    return v;
}

int RunView(const ViewArgs& a) {
    const std::string path = fs::absolute(a.input).lexically_normal().string();
    const auto t0 = std::chrono::steady_clock::now();
    ViewPyramid pyramid(OpenRelightable(a.input), a.input, uint64_t(a.memory_mb) << 20);
    const RexrHeader& h = pyramid.Header();
    // The overview first (what every view relights while the model loads), then the model on a
    // thread of its own while the page is served.
    std::mutex load_mu;
    std::condition_variable overview_cv;
    bool overview_tried = false;  // LoadOverview has returned (or thrown)
    bool first_sent = false;      // a view has been rendered for a page
    std::string load_error;
    double load_s = 0;
    std::thread loader([&] {
        try {
            {
                struct Tried {  // however LoadOverview ends, the views waiting for it go on
                    std::mutex& mu;
                    bool& flag;
                    std::condition_variable& cv;
                    ~Tried() {
                        std::lock_guard<std::mutex> lock(mu);
                        flag = true;
                        cv.notify_all();
                    }
                } tried{load_mu, overview_tried, overview_cv};
                pyramid.LoadOverview();
            }
            if (h.overview_level > 0) {
                // The first view (the browser starting, the overview relit) has the two cores
                // before the model's read takes them: it waits until that view is sent, 2 s at most.
                std::unique_lock<std::mutex> lock(load_mu);
                overview_cv.wait_for(lock, std::chrono::seconds(2), [&] { return first_sent; });
            }
            ProgressBar bar("view: reading the model");  // on a terminal only
            pyramid.Load(bar.Fn());
            std::lock_guard<std::mutex> lock(load_mu);
            load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        } catch (const std::exception& e) {
            std::lock_guard<std::mutex> lock(load_mu);
            load_error = e.what();
            std::fprintf(stderr, "screenlit: %s\n", e.what());
        }
    });
    struct Joiner {
        std::thread& t;
        ~Joiner() { t.join(); }
    } joiner{loader};

    double pixel_mm = h.pixel_mm;  // the file's; a stored scale changes it (under load_mu)
    LocalServer server("screenlit view", (size_t(8) << 20) + 4096);  // an annotation page: 8 MiB at most
    httplib::Server& svr = server.Http();
    server.ServeAssets("view.html", {"view.html", "view.js", "view.css"});
    svr.Get("/api/info", [&](const httplib::Request&, httplib::Response& res) {
        std::lock_guard<std::mutex> lock(load_mu);
        nlohmann::json modes = nlohmann::json::array();
        for (RelightMode m : AllRelightModes()) {
            if (m == RelightMode::Height && !h.has_height)
                continue;
            nlohmann::json params = nlohmann::json::array();
            for (const ModeParamSpec& p : ModeParamSpecs(m))
                params.push_back({{"name", p.name}, {"lo", p.lo}, {"hi", p.hi}, {"value", p.value}});
            modes.push_back({{"name", RelightModeName(m)}, {"params", params}});
        }
        Json(res, {{"path", path},
                   {"name", fs::path(path).filename().string()},
                   {"width", h.width},
                   {"height", h.height},
                   {"format", h.format},
                   {"layout", h.layout},
                   {"order", h.order},
                   {"color_space", h.color_space},
                   {"default_light", {h.default_light.x, h.default_light.y, h.default_light.z}},
                   {"sampled_cone_deg", h.sampled_cone_deg},
                   {"pixel_size_mm", pixel_mm},
                   {"has_height", h.has_height},
                   {"height_units", h.height_units},
                   {"annotations_file", AnnotationsPathFor(path)},
                   {"levels", pyramid.Levels()},
                   {"kept_level", pyramid.FinestKept()},
                   {"kept_mb", double(pyramid.KeptBytes()) / (1 << 20)},
                   {"loaded", pyramid.Loaded()},
                   {"loaded_rows", pyramid.LoadedRows()},
                   {"load_s", load_s},
                   {"error", load_error},
                   {"modes", modes}});
    });
    // The view a request names, rendered; false (the response filled) when it cannot be: 400 for a
    // bad query, 503 while the model loads (the page asks again), 410 when it cannot be shown.
    auto render = [&](const httplib::Request& req, httplib::Response& res, ViewRequest& v, ViewPixels& px) {
        try {
            v = ParseView(req, h);
        } catch (const Error& e) {
            Fail(res, 400, e.what());
            return false;
        }
        {
            // The first views of a page wait for the overview (a fraction of a second) rather
            // than answer 503 and be asked again.
            std::unique_lock<std::mutex> lock(load_mu);
            overview_cv.wait_for(lock, std::chrono::seconds(10), [&] { return overview_tried; });
        }
        const bool loaded = pyramid.Loaded();
        try {
            px = pyramid.Render(v);
        } catch (const Error& e) {
            std::lock_guard<std::mutex> lock(load_mu);
            Fail(res, loaded || !load_error.empty() ? 410 : 503, load_error.empty() ? e.what() : load_error);
            return false;
        }
        {
            std::lock_guard<std::mutex> lock(load_mu);
            first_sent = true;
        }
        overview_cv.notify_all();
        return true;
    };
    svr.Get("/api/render", [&](const httplib::Request& req, httplib::Response& res) {
        const auto start = std::chrono::steady_clock::now();
        ViewRequest v;
        ViewPixels px;
        if (!render(req, res, v, px))
            return;
        if (req.has_param("compare")) {
            // A comparison: B relit from the same gathered model (the same window and position),
            // composed here: "split" (B from window column `at`) or "side" (A's pixels, then B's).
            const std::string kind = req.get_param_value("compare");
            ViewPixels pb;
            try {
                if (kind != "split" && kind != "side")
                    throw Error("compare=" + kind + ": not split or side");
                const ViewRequest vb = ParseView(req, h, "b.");
                const double at = req.has_param("at") ? ParseNumber(req.get_param_value("at"), "at") : 0.0;
                if (kind == "split" && !(at >= 0 && at <= px.width))
                    throw Error("at: outside 0-" + std::to_string(px.width));
                pb = pyramid.Render(vb);
                if (pb.rgba.size() != px.rgba.size())
                    throw Error("internal error: the two sides differ in size");
                if (kind == "split") {
                    const size_t from = size_t(at) * 4, row = size_t(px.width) * 4;
                    for (int y = 0; y < px.height; ++y)
                        std::copy(pb.rgba.begin() + std::ptrdiff_t(y * row + from), pb.rgba.begin() + std::ptrdiff_t((y + 1) * row),
                                  px.rgba.begin() + std::ptrdiff_t(y * row + from));
                } else {
                    px.rgba.insert(px.rgba.end(), pb.rgba.begin(), pb.rgba.end());
                }
                px.provisional = px.provisional || pb.provisional;
            } catch (const Error& e) {
                Fail(res, 400, e.what());
                return;
            }
        }
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
        res.set_header("Cache-Control", "no-store");
        res.set_header("X-Screenlit-Level", std::to_string(px.level));
        res.set_header("X-Screenlit-Provisional", px.provisional ? "1" : "0");
        res.set_header("X-Screenlit-Ms", std::to_string(ms));
        res.set_content(reinterpret_cast<const char*>(px.rgba.data()), px.rgba.size(), "application/octet-stream");
    });
    svr.Get("/api/snapshot.png", [&](const httplib::Request& req, httplib::Response& res) {
        ViewRequest v;
        ViewPixels px;
        if (!render(req, res, v, px))
            return;
        if (px.provisional) {
            Fail(res, 503, path + ": the model is still being read; the snapshot will be at full detail once it is in");
            return;
        }
        // The view as an sRGB PNG, the light, mode and parameters in its text chunks.
        Image img(px.width, px.height, 4);
        for (size_t i = 0; i < px.rgba.size(); ++i)
            img.pixels[i] = px.rgba[i] / 255.0f;
        char light[96];
        std::snprintf(light, sizeof light, "%.6f,%.6f,%.6f", v.light.x, v.light.y, v.light.z);
        const fs::path dir = fs::temp_directory_path() / ("screenlit-view-" + RandomToken());
        fs::create_directories(dir);
        const std::string file = (dir / "snapshot.png").string();
        std::vector<uint8_t> bytes;
        try {
            WriteImage(file, img, PixelType::UInt8, true, {"R", "G", "B", "A"},
                       {{"Software", "screenlit view"},
                        {"screenlit:source", path},
                        {"screenlit:light", light},
                        {"screenlit:mode", RelightModeName(v.mode)},
                        {"screenlit:modeParams", ModeParamString(v.params, v.mode)}});
            bytes = ReadFileBytes(file, uint64_t(1) << 30);
        } catch (...) {
            fs::remove_all(dir);
            throw;
        }
        fs::remove_all(dir);
        res.set_header("Cache-Control", "no-store");
        res.set_header("Content-Disposition", "attachment; filename=\"" + fs::path(path).stem().string() + "_" +
                                                  RelightModeName(v.mode) + ".png\"");
        res.set_content(reinterpret_cast<const char*>(bytes.data()), bytes.size(), "image/png");
    });

    // The annotations and measures beside the file (annotations.h): read as they are, written
    // whole (checked, then a temporary renamed into place).
    std::mutex notes_mu;
    svr.Get("/api/annotations", [&](const httplib::Request&, httplib::Response& res) {
        std::lock_guard<std::mutex> lock(notes_mu);
        try {
            const std::string text = ReadAnnotations(path);
            res.set_header("Cache-Control", "no-store");
            res.set_content(text.empty() ? std::string("{\"type\": \"AnnotationPage\", \"items\": []}") : text,
                            "application/ld+json");
        } catch (const Error& e) {
            Fail(res, 422, e.what());
        }
    });
    svr.Put("/api/annotations", [&](const httplib::Request& req, httplib::Response& res) {
        std::lock_guard<std::mutex> lock(notes_mu);
        try {
            const AnnotationSummary s = WriteAnnotations(path, req.body);
            Json(res, {{"file", AnnotationsPathFor(path)}, {"annotations", s.annotations}, {"measures", s.measures}});
        } catch (const Error& e) {
            Fail(res, 400, e.what());
        }
    });
    // A scale drawn on a ruler in the photo, stored into the file on request: the .rexr rewritten
    // with it (the same model; a temporary renamed over the file), and read from then on.
    std::mutex store_mu;  // one rewrite of the file at a time
    svr.Post("/api/pixel-size", [&](const httplib::Request& req, httplib::Response& res) {
        std::lock_guard<std::mutex> store(store_mu);
        try {
            const double mm = ParseNumber(req.get_param_value("mm"), "mm");
            if (!(mm >= 1e-6 && mm <= 1e3))
                throw Error("mm: outside 1e-6 to 1000");
            if (h.format != "rexr")
                throw Error(path + ": only a .rexr stores its pixel size (screenlit convert it to one); the scale stays "
                                   "in the annotations");
            if (!pyramid.Loaded()) {
                Fail(res, 503, path + ": the model is still being read; store the scale once it is in");
                return;
            }
            const auto t0 = std::chrono::steady_clock::now();
            CopyRexr(path, path, [&](RexrHeader& x) { x.pixel_mm = mm; }, {}, true);
            pyramid.Reopen(OpenRelightable(path));
            {
                std::lock_guard<std::mutex> lock(load_mu);
                pixel_mm = mm;
            }
            Json(res, {{"file", path},
                       {"pixel_size_mm", mm},
                       {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}});
        } catch (const Error& e) {
            Fail(res, 400, e.what());
        }
    });
    // The height layer along a drawn line (the profile the page plots).
    svr.Get("/api/profile", [&](const httplib::Request& req, httplib::Response& res) {
        try {
            auto num = [&](const char* key) {
                if (!req.has_param(key))
                    throw Error(std::string("profile: ") + key + " is missing");
                return ParseNumber(req.get_param_value(key), key);
            };
            const double x0 = num("x0"), y0 = num("y0"), x1 = num("x1"), y1 = num("y1"), n = num("n");
            if (!(n >= 2 && n <= 4096))
                throw Error("profile: n outside 2-4096");
            const std::vector<float> z = pyramid.HeightProfile(x0, y0, x1, y1, int(n));
            nlohmann::json v = nlohmann::json::array();
            for (float f : z)
                v.push_back(std::isfinite(f) ? nlohmann::json(f) : nlohmann::json(nullptr));
            Json(res, {{"units", h.height_units}, {"heights", v}});
        } catch (const Error& e) {
            Fail(res, 400, e.what());
        }
    });

    const std::string url = server.Bind(a.listen, a.port);
    std::printf("screenlit: open %s\n", url.c_str());
    std::printf("screenlit: %s, %d x %d (%s, %s); levels in memory from %d of %d (%.0f MiB), reading them now; "
                "Ctrl-C stops the server\n",
                a.input.c_str(), h.width, h.height, h.format.c_str(), h.layout.c_str(), pyramid.FinestKept(),
                pyramid.Levels(), double(pyramid.KeptBytes()) / (1 << 20));
    if (h.overview_level == 0 && RexrOverviewLevel(h.width, h.height) > 0) {
        // A large file the first view cannot come early from (docs/viewer.md): say how to give it one.
        const std::string why = h.format == "rexr"          ? "written before there was one"
                                : h.format == "relight-web" ? "a relight web folder"
                                                            : "a ." + h.format + " file";
        std::printf("screenlit: %s has no overview part (%s), so the first view waits for the whole model; "
                    "screenlit convert %s -o NAME.rexr writes one\n",
                    a.input.c_str(), why.c_str(), a.input.c_str());
    }
    std::fflush(stdout);
    if (a.open)
        std::system(("xdg-open " + ShellQuote(url) + " >/dev/null 2>&1 &").c_str());
    server.Run();
    return 0;
}

}  // namespace

RunFn SetupView(CLI::App& cmd) {
    auto a = std::make_shared<ViewArgs>();
    cmd.add_option("input", a->input, "a relightable: .rexr (any layout), .rti, .ptm or a relight web folder")
        ->required();
    cmd.add_option("--port", a->port, "TCP port (0 = any free one)")->check(CLI::Range(0, 65535))->capture_default_str();
    cmd.add_option("--listen", a->listen, "address to listen on (default loopback only)");
    cmd.add_option("--memory-mb", a->memory_mb,
                   "keep pyramid levels in memory up to this size; finer levels are read from the file for the "
                   "region in view")
        ->check(CLI::Range(64, 1 << 20))
        ->capture_default_str();
    cmd.add_flag("--open", a->open, "open the page in the default browser");
    return [a] { return RunView(*a); };
}

}  // namespace screenlit::cli
