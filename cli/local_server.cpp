// SPDX-License-Identifier: MIT
#include "local_server.h"

#include <atomic>
#include <csignal>
#include <random>

#include "screenlit/error.h"
#include "web_assets.h"

namespace screenlit::cli {

namespace {

std::atomic<httplib::Server*> g_server{nullptr};
void OnSignal(int) {
    if (httplib::Server* s = g_server.load())
        s->stop();
}

bool SameToken(const std::string& a, const std::string& b) {  // constant time in the length
    if (a.size() != b.size())
        return false;
    unsigned d = 0;
    for (size_t i = 0; i < a.size(); ++i)
        d |= unsigned(a[i] ^ b[i]);
    return d == 0;
}

std::string CookieToken(const httplib::Request& req) {
    const std::string c = req.get_header_value("Cookie");
    const std::string key = "screenlit_token=";
    const size_t at = c.find(key);
    if (at == std::string::npos)
        return "";
    const size_t end = c.find(';', at);
    return c.substr(at + key.size(), end == std::string::npos ? std::string::npos : end - at - key.size());
}

}  // namespace

std::string RandomToken() {
    std::random_device rd;
    std::string t;
    const char* hex = "0123456789abcdef";
    for (int i = 0; i < 32; ++i)
        t.push_back(hex[rd() % 16]);
    return t;
}

void Json(httplib::Response& res, const nlohmann::json& j, int status) {
    res.status = status;
    res.set_header("Cache-Control", "no-store");
    res.set_content(j.dump(), "application/json");
}

void Fail(httplib::Response& res, int status, const std::string& message) { Json(res, {{"error", message}}, status); }

std::string ShellQuote(const std::string& s) {
    std::string q = "'";
    for (char c : s)
        q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

LocalServer::LocalServer(const std::string& what, size_t payload_max) : token_(RandomToken()) {
    svr_.set_payload_max_length(payload_max);
    // A browser keeps several keep-alive connections, each holding a server thread while it
    // lasts: more threads than httplib's default 8, so that a second tab or a script is served.
    svr_.new_task_queue = [] { return new httplib::ThreadPool(32); };
    svr_.set_pre_routing_handler([this, what](const httplib::Request& req, httplib::Response& res) {
        std::string t = req.get_param_value("token");
        if (t.empty())
            t = req.get_header_value("X-Screenlit-Token");
        if (t.empty())
            t = CookieToken(req);
        if (!SameToken(t, token_)) {
            res.status = 403;
            res.set_content("403: this URL needs the token " + what + " printed\n", "text/plain");
            return httplib::Server::HandlerResponse::Handled;
        }
        if (on_request_)
            on_request_(req);
        return httplib::Server::HandlerResponse::Unhandled;
    });
    svr_.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
        std::string message = "internal error";
        try {
            std::rethrow_exception(ep);
        } catch (const std::exception& e) {
            message = e.what();
        } catch (...) {
        }
        Fail(res, 500, message);
    });
}

void LocalServer::ServeAssets(const std::string& index, const std::vector<std::string>& names) {
    for (size_t i = 0; i < kWebAssetCount; ++i) {
        const WebAsset& asset = kWebAssets[i];
        if (std::find(names.begin(), names.end(), asset.name) == names.end())
            continue;
        auto serve = [&asset, this](const httplib::Request&, httplib::Response& res) {
            res.set_header("Set-Cookie", "screenlit_token=" + token_ + "; Path=/; SameSite=Strict; HttpOnly");
            res.set_header("Cache-Control", "no-store");
            res.set_content(reinterpret_cast<const char*>(asset.data), asset.size, asset.type);
        };
        svr_.Get("/" + std::string(asset.name), serve);
        if (index == asset.name)
            svr_.Get("/", serve);
    }
}

std::string LocalServer::Bind(const std::string& listen, int port) {
    const int p = port == 0 ? svr_.bind_to_any_port(listen) : (svr_.bind_to_port(listen, port) ? port : -1);
    if (p < 0)
        throw Error(listen + ":" + std::to_string(port) + ": cannot listen (port in use? try --port 0)");
    const std::string host = listen == "0.0.0.0" ? "127.0.0.1" : listen;
    return "http://" + host + ":" + std::to_string(p) + "/?token=" + token_;
}

void LocalServer::Run() {
    g_server = &svr_;
    // Stop serving and finish cleanly (main's handlers would end the process at once;
    // SIGXFSZ is already ignored there: a file-size limit fails a write with EFBIG).
    std::signal(SIGINT, OnSignal);
    std::signal(SIGTERM, OnSignal);
    svr_.listen_after_bind();
    g_server = nullptr;
}

}  // namespace screenlit::cli
