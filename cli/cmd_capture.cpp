// SPDX-License-Identifier: MIT
// screenlit capture --config CFG --out DIR [--port P] [--camera-command CMD] [--adaptive] …
//
// A local HTTP server (cpp-httplib) in front of core's Shoot: it serves the capture page
// (web/, embedded), the patterns, takes the photos and runs the fit. Thin by design: what
// is stored where, and when a photo is acceptable, is decided by core (shoot.h).
//
// Security: loopback only unless --listen says otherwise; every request needs the random
// token of the printed URL (query `token`, header X-Screenlit-Token, or the cookie the page
// gets); one browser at a time holds the shoot (a session id, released 10 s after its last
// request); uploads are bounded in size, named by the server (the client sends an index),
// and a finished shoot is never written again.
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <thread>

#include <nlohmann/json.hpp>

#include "colour_args.h"
#include "command.h"
#include "screenlit/error.h"
#include "screenlit/ocio.h"
#include "screenlit/shoot.h"
#include "screenlit/staged_output.h"
#include "local_server.h"

namespace screenlit::cli {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct CaptureArgs {
    std::string config, out, camera_command, listen = "127.0.0.1", colorspace, ocio_config;
    int port = 8642, settle_ms = 700, camera_timeout = 60, max_upload_mb = 64;
    bool open = false, adaptive = false;
    double threshold = 4.0;
    int max_samples = 120, max_order = 5;
};

std::vector<std::string> SetupSteps(const CaptureConfig& cfg, bool webcam) {
    const Monitor& m = cfg.monitors[0];
    char buf[400];
    std::vector<std::string> s;
    s.push_back("Darken the room: the screen must be the only light on the object.");
    std::snprintf(buf, sizeof buf,
                  "Show this page full screen on the monitor of the configuration (%.0f x %.0f mm, %d x %d pixels).",
                  m.width_mm, m.height_mm, m.width_px, m.height_px);
    s.push_back(buf);
    std::snprintf(buf, sizeof buf,
                  "Put the object %.0f mm from the screen's centre, facing the screen (the configuration's object point; "
                  "the screen's plane as in the configuration).",
                  Length(m.center_mm));
    s.push_back(buf);
    std::snprintf(buf, sizeof buf, "%s at (%.0f, %.0f, %.0f) mm from the object, looking at it, %.0f mm of the object across the frame.",
                  webcam ? "Put the webcam" : "Put the camera", cfg.camera.position_mm.x, cfg.camera.position_mm.y,
                  cfg.camera.position_mm.z, cfg.camera.field_width_mm);
    s.push_back(buf);
    if (cfg.gray_card.present) {
        std::snprintf(buf, sizeof buf, "Put the gray card (reflectance %.0f %%) beside the object, inside the frame.",
                      cfg.gray_card.reflectance * 100);
        s.push_back(buf);
    }
    s.push_back(webcam ? "Allow the camera when the browser asks; do not move camera or object until the end."
                       : "Check the camera is tethered and the command works; do not move camera or object until the end.");
    return s;
}

// The shoot's options from the command line and the configuration.
ShootOptions MakeShootOptions(const CaptureArgs& a, const CaptureConfig& cfg, bool webcam) {
    ShootOptions so;
    so.adaptive = a.adaptive;
    so.photo_extension = webcam ? "png" : cfg.photo_extension;
    so.max_upload_bytes = size_t(a.max_upload_mb) << 20;
    so.adapt.threshold = a.threshold;
    so.adapt.max_samples = size_t(std::max(1, a.max_samples));
    so.adapt.max_order = a.max_order;
    // Colour: named flags, else the configuration's calibration; webcam PNGs are sRGB.
    if (!a.ocio_config.empty() || !a.colorspace.empty())
        so.fit.decode = MakeInputDecode(a.ocio_config, a.colorspace);
    else if (!cfg.color.input_colorspace.empty())
        so.fit.decode = MakeInputDecode(cfg.color.ocio_config, cfg.color.input_colorspace);
    if (!so.fit.decode)
        so.fit.encoding = ParseInputEncoding(a.colorspace);
    return so;
}

// POST /api/trigger/N: the camera command takes photo N into the shoot's folder.
void TriggerCamera(const CaptureArgs& a, Shoot& shoot, int index, httplib::Response& res) {
    std::string target;
    try {
        target = shoot.CameraTarget(index);
    } catch (const Error& e) {
        return Fail(res, 400, e.what());
    }
    std::error_code ec;
    fs::remove(target, ec);
    std::string cmd = a.camera_command;
    for (size_t at; (at = cmd.find("{file}")) != std::string::npos;)
        cmd.replace(at, 6, ShellQuote(target));
    const int rc = std::system(cmd.c_str());
    const auto until = Clock::now() + std::chrono::seconds(a.camera_timeout);
    while (!fs::exists(target) && Clock::now() < until)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (!fs::exists(target))
        return Fail(res, 502, "the camera command " + std::string(rc ? "failed (exit " + std::to_string(rc) + ")"
                                                                  : "wrote no file") +
                                  " within " + std::to_string(a.camera_timeout) + " s: " + cmd);
    try {
        shoot.StoreFile(index, target);
    } catch (const Error& e) {
        return Fail(res, 400, e.what());
    }
    const ShootStatus st = shoot.Status();
    Json(res, {{"captured", st.captured}, {"total", st.total}});
}

// GET /api/result.rexr: the fitted file, streamed.
void SendResult(Shoot& shoot, httplib::Response& res) {
    if (shoot.Status().state != ShootState::Done)
        return Fail(res, 409, "no result yet");
    auto in = std::make_shared<std::ifstream>(shoot.ResultPath(), std::ios::binary);
    const auto size = fs::file_size(shoot.ResultPath());
    res.set_header("Content-Disposition", "attachment; filename=\"result.rexr\"");
    res.set_content_provider(size_t(size), "application/octet-stream",
                             [in](size_t offset, size_t length, httplib::DataSink& sink) {
                                 std::vector<char> buf(std::min<size_t>(length, 1 << 20));
                                 in->seekg(std::streamoff(offset));
                                 in->read(buf.data(), std::streamsize(buf.size()));
                                 sink.write(buf.data(), size_t(in->gcount()));
                                 return bool(*in);
                             });
}

int RunCapture(const CaptureArgs& a) {
    const CaptureConfig cfg = LoadCaptureConfig(a.config);
    if (a.settle_ms < 0 || a.settle_ms > 60000)
        throw UsageError("--settle-ms " + std::to_string(a.settle_ms) + ": outside 0-60000");
    if (a.max_upload_mb < 1 || a.max_upload_mb > 4096)
        throw UsageError("--max-upload-mb " + std::to_string(a.max_upload_mb) + ": outside 1-4096");
    const bool webcam = a.camera_command.empty();
    if (!webcam && a.camera_command.find("{file}") == std::string::npos)
        throw UsageError("--camera-command: must contain {file}, where the photo is to be written");
    const ShootOptions so = MakeShootOptions(a, cfg, webcam);
    Shoot shoot(cfg, a.out, so);

    std::mutex session_mu;
    std::string session;
    Clock::time_point last_seen{};
    std::thread worker;
    std::atomic<bool> working{false};

    LocalServer server("screenlit capture", so.max_upload_bytes + (1 << 20));
    httplib::Server& svr = server.Http();
    server.OnRequest([&](const httplib::Request& req) {
        const std::string s = req.get_header_value("X-Screenlit-Session");
        std::lock_guard<std::mutex> lock(session_mu);
        if (!s.empty() && s == session)
            last_seen = Clock::now();
    });
    // The session that holds the shoot; other browsers get 409 while it is alive.
    auto holds = [&](const httplib::Request& req, httplib::Response& res) {
        std::lock_guard<std::mutex> lock(session_mu);
        if (session.empty() || req.get_header_value("X-Screenlit-Session") != session) {
            Fail(res, 409, "another browser holds this shoot; reload to take it over once it is closed");
            return false;
        }
        return true;
    };

    server.ServeAssets("index.html", {"index.html", "capture.js", "style.css"});
    svr.Post("/api/claim", [&](const httplib::Request& req, httplib::Response& res) {
        std::lock_guard<std::mutex> lock(session_mu);
        const std::string mine = req.get_header_value("X-Screenlit-Session");
        const double idle = std::chrono::duration<double>(Clock::now() - last_seen).count();
        if (!session.empty() && mine != session && idle < 10.0) {
            char buf[160];
            std::snprintf(buf, sizeof buf, "another browser is running this shoot (seen %.0f s ago)", idle);
            return Fail(res, 409, buf);
        }
        if (mine.empty() || mine != session)
            session = RandomToken();
        last_seen = Clock::now();
        Json(res, {{"session", session}});
    });
    svr.Get("/status", [&](const httplib::Request&, httplib::Response& res) {
        const ShootStatus st = shoot.Status();
        Json(res, {{"state", ShootStateName(st.state)},
                   {"captured", st.captured},
                   {"total", st.total},
                   {"round", st.round},
                   {"adaptive", a.adaptive},
                   {"message", st.message}});
    });
    svr.Get("/api/plan", [&](const httplib::Request&, httplib::Response& res) {
        const std::vector<ShootItem> items = shoot.Items();
        nlohmann::json list = nlohmann::json::array();
        int brightest = 0;
        for (const ShootItem& it : items) {
            list.push_back({{"index", it.index}, {"label", it.label}, {"done", it.done}, {"exposure", it.exposure}});
            if (it.intensity > items[size_t(brightest)].intensity)
                brightest = it.index;
        }
        Json(res, {{"mode", webcam ? "webcam" : "camera"},
                   {"settle_ms", a.settle_ms},
                   {"round", shoot.Status().round},
                   {"brightest", brightest},
                   {"monitor_px", {shoot.Config().monitors[0].width_px, shoot.Config().monitors[0].height_px}},
                   {"setup", SetupSteps(shoot.Config(), webcam)},
                   {"items", list}});
    });
    svr.Get(R"(/pattern/(\d{1,6}))", [&](const httplib::Request& req, httplib::Response& res) {
        const std::vector<uint8_t> png = ReadFileBytes(shoot.PatternPath(std::stoi(req.matches[1])), 64 << 20);
        res.set_header("Cache-Control", "no-store");
        res.set_content(reinterpret_cast<const char*>(png.data()), png.size(), "image/png");
    });
    svr.Post(R"(/api/shot/(\d{1,6}))", [&](const httplib::Request& req, httplib::Response& res) {
        if (!holds(req, res))
            return;
        if (!webcam)
            return Fail(res, 400, "this shoot uses the camera command; photos are not uploaded");
        const std::string type = req.get_header_value("Content-Type");
        if (type != "image/png" && type != "image/jpeg" && type != "image/tiff")
            return Fail(res, 415, "expected an image/png upload, got '" + type.substr(0, 60) + "'");
        try {
            shoot.StoreBytes(std::stoi(req.matches[1]), req.body);
        } catch (const Error& e) {
            const std::string w = e.what();
            return Fail(res, w.find("disk full") != std::string::npos ? 507
                             : w.find("finished") != std::string::npos || w.find("running") != std::string::npos ? 409
                                                                                                                  : 400,
                        w);
        }
        const ShootStatus st = shoot.Status();
        Json(res, {{"captured", st.captured}, {"total", st.total}});
    });
    svr.Post(R"(/api/trigger/(\d{1,6}))", [&](const httplib::Request& req, httplib::Response& res) {
        if (!holds(req, res))
            return;
        if (webcam)
            return Fail(res, 400, "no --camera-command: the page uploads webcam frames");
        TriggerCamera(a, shoot, std::stoi(req.matches[1]), res);
    });
    svr.Post("/api/finish", [&](const httplib::Request& req, httplib::Response& res) {
        if (!holds(req, res))
            return;
        const ShootStatus st = shoot.Status();
        if (st.captured < st.total)
            return Fail(res, 409, std::to_string(st.total - st.captured) + " photos are still missing");
        bool expected = false;
        if (working.compare_exchange_strong(expected, true)) {
            if (worker.joinable())
                worker.join();
            worker = std::thread([&] {
                shoot.Finish();
                working = false;
            });
        }
        Json(res, {{"state", "fitting"}}, 202);
    });
    svr.Post("/api/event", [&](const httplib::Request& req, httplib::Response& res) {
        if (!holds(req, res))
            return;
        shoot.Note("the page says: " + req.body.substr(0, 300));
        std::fprintf(stderr, "screenlit: page: %s\n", req.body.substr(0, 300).c_str());
        Json(res, {{"ok", true}});
    });
    svr.Get("/api/relit.png", [&](const httplib::Request& req, httplib::Response& res) {
        try {
            const Vec3 l = ParseLightDirection(req.get_param_value("light"), "light");
            res.set_header("Cache-Control", "no-store");
            res.set_content(shoot.RelitPng(l), "image/png");
        } catch (const Error& e) {
            Fail(res, 409, e.what());
        }
    });
    svr.Get("/api/result.rexr", [&](const httplib::Request&, httplib::Response& res) { SendResult(shoot, res); });

    const std::string url = server.Bind(a.listen, a.port);
    std::printf("screenlit: open %s\n", url.c_str());
    std::printf("screenlit: shoot in %s (%d photos in round %d); Ctrl-C stops the server, the photos stay\n",
                a.out.c_str(), shoot.Status().total, shoot.Status().round);
    std::fflush(stdout);
    if (a.open)
        std::system(("xdg-open " + ShellQuote(url) + " >/dev/null 2>&1 &").c_str());
    server.Run();
    if (worker.joinable())
        worker.join();
    const ShootStatus st = shoot.Status();
    std::printf("screenlit: %s, %d of %d photos%s%s\n", ShootStateName(st.state), st.captured, st.total,
                st.message.empty() ? "" : ": ", st.message.c_str());
    return st.state == ShootState::Done ? 0 : 3;
}

}  // namespace

RunFn SetupCapture(CLI::App& cmd) {
    auto a = std::make_shared<CaptureArgs>();
    cmd.add_option("--config", a->config, "capture configuration (one monitor)")->required();
    cmd.add_option("--out", a->out, "the shoot's folder (created, or resumed)")->required();
    cmd.add_option("--port", a->port, "TCP port (0 = any free one)")->check(CLI::Range(0, 65535))->capture_default_str();
    cmd.add_option("--listen", a->listen, "address to listen on (default loopback only)");
    cmd.add_option("--camera-command", a->camera_command,
                   "instead of the webcam, run this per pattern; {file} is where the photo must appear "
                   "(e.g. 'gphoto2 --capture-image-and-download --filename {file}')");
    cmd.add_option("--camera-timeout", a->camera_timeout, "seconds to wait for the camera's file")->check(CLI::Range(1, 3600));
    cmd.add_option("--settle-ms", a->settle_ms, "wait after showing a pattern before taking the photo (ms)");
    cmd.add_option("--max-upload-mb", a->max_upload_mb, "largest photo accepted (MiB)");
    cmd.add_flag("--open", a->open, "open the page in the default browser");
    cmd.add_flag("--adaptive", a->adaptive, "adaptive capture: rounds of smaller patches until --threshold");
    cmd.add_option("--threshold", a->threshold, "adaptive: stop at this leave-one-out RMSE (0-255)");
    cmd.add_option("--max-samples", a->max_samples, "adaptive: at most this many photos");
    cmd.add_option("--max-order", a->max_order, "adaptive: highest HSH order");
    AddColourOptions(cmd, a->colorspace, a->ocio_config, "the config's calibration, else sRGB");
    return [a] { return RunCapture(*a); };
}

}  // namespace screenlit::cli
