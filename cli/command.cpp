// SPDX-License-Identifier: MIT
// What every command shares (command.h): the checks of typed values, the nearest command name.
#include "command.h"

#include <algorithm>
#include <numeric>

#include "screenlit/hsh.h"

namespace screenlit::cli {

CLI::Validator LightDirectionCheck() {
    return CLI::Validator(
        [](std::string& text) -> std::string {
            try {
                ParseLightDirection(text, "light");
            } catch (const Error& e) {
                const std::string m = e.what();
                return m.rfind("light: ", 0) == 0 ? m.substr(7) : m;
            }
            return "";
        },
        "x,y,z");
}

int ParseHshOrder(const std::string& text) {
    if (text == "auto")
        return 0;
    size_t used = 0;
    int n = 0;
    try {
        n = std::stoi(text, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (used != text.size() || n < 1 || n > kMaxHshOrder)
        throw UsageError("expected auto or an order 1-" + std::to_string(kMaxHshOrder) + ", got '" + text + "'");
    return n;
}

CLI::Validator HshOrderCheck() {
    return CLI::Validator(
        [](std::string& text) -> std::string {
            try {
                ParseHshOrder(text);
            } catch (const UsageError& e) {
                return e.what();
            }
            return "";
        },
        "1-" + std::to_string(kMaxHshOrder) + "|auto");
}

std::string NearestName(const std::string& typed, const std::vector<std::string>& names) {
    std::string best;
    size_t best_d = 3;
    for (const std::string& n : names) {
        // Levenshtein distance, one row at a time.
        std::vector<size_t> row(n.size() + 1);
        std::iota(row.begin(), row.end(), size_t(0));
        for (size_t i = 1; i <= typed.size(); ++i) {
            size_t diag = row[0];
            row[0] = i;
            for (size_t j = 1; j <= n.size(); ++j) {
                const size_t up = row[j];
                row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (typed[i - 1] == n[j - 1] ? 0 : 1)});
                diag = up;
            }
        }
        if (row.back() < best_d) {
            best_d = row.back();
            best = n;
        }
    }
    return best;
}

}  // namespace screenlit::cli
