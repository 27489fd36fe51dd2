// SPDX-License-Identifier: MIT
// screenlit — the one exception type of the core library.
//
// Core functions throw screenlit::Error for bad input; the message is a complete
// one-line description that names the file (and key) at fault, ready for
// "screenlit: error: <what()>". The OIIO plugin catches it at its boundary.
#pragma once

#include <stdexcept>
#include <string>

namespace screenlit {

class Error : public std::runtime_error {
public:
    /// Line breaks in `what` (a library's multi-line message quoted in it, such as OIIO's
    /// "…\nBad JPEG header…") become "; ": the message stays one line.
    explicit Error(const std::string& what) : std::runtime_error(OneLine(what)) {}

private:
    static std::string OneLine(std::string s) {
        while (!s.empty() && (s.back() == '\n' || s.back() == '\r'))
            s.pop_back();
        for (size_t at; (at = s.find_first_of("\r\n")) != std::string::npos;) {
            size_t end = at;
            while (end < s.size() && (s[end] == '\n' || s[end] == '\r'))
                ++end;
            s.replace(at, end - at, "; ");
        }
        return s;
    }
};

}  // namespace screenlit
