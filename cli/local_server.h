// SPDX-License-Identifier: MIT
// screenlit CLI — the local web server pattern `capture` and `view` share (cpp-httplib):
// loopback unless told otherwise, every request needs the random token of the printed URL
// (query `token`, header X-Screenlit-Token, or the cookie the page gets), the embedded page
// (web/), JSON errors, Ctrl-C stops it cleanly.
#pragma once

#include <httplib.h>

#include <functional>
#include <string>

#include <nlohmann/json.hpp>

namespace screenlit::cli {

/// 32 random hex digits (the URL's token, capture's session ids).
std::string RandomToken();
void Json(httplib::Response& res, const nlohmann::json& j, int status = 200);
void Fail(httplib::Response& res, int status, const std::string& message);
/// '…' with embedded quotes closed and escaped, for a shell.
std::string ShellQuote(const std::string& s);

class LocalServer {
public:
    /// `what` names the command in the 403 message ("screenlit capture").
    LocalServer(const std::string& what, size_t payload_max);
    httplib::Server& Http() { return svr_; }
    const std::string& Token() const { return token_; }
    /// Called for every request that passed the token check (capture's session bookkeeping).
    void OnRequest(std::function<void(const httplib::Request&)> fn) { on_request_ = std::move(fn); }
    /// Serves the embedded files `names` (web/), and `/` as `index`.
    void ServeAssets(const std::string& index, const std::vector<std::string>& names);
    /// Binds (port 0: any free one; Error when it cannot) and returns the page's URL with its token.
    std::string Bind(const std::string& listen, int port);
    /// Prints nothing; serves until Ctrl-C / SIGTERM, then returns.
    void Run();

private:
    httplib::Server svr_;
    std::string token_;
    std::function<void(const httplib::Request&)> on_request_;
};

}  // namespace screenlit::cli
