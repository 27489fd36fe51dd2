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
    explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace screenlit
