// SPDX-License-Identifier: MIT
// screenlit (private) — small pieces every raster pass needs: the median of a sample, and a
// flood fill over a W × H grid (masks, connected components, blobs).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace screenlit {

/// The upper median (v[n/2] of the sorted values); 0 for an empty sample.
template <class T>
T Median(std::vector<T> v) {
    if (v.empty())
        return T(0);
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    return v[v.size() / 2];
}

/// A flood fill over the 4 (or, with `eight`, 8) neighbours of a W × H grid (index y·W + x) from
/// the indices on `stack`: every neighbour j for which enter(j) is true (enter marks it, so it is
/// entered once) is visited in turn, visit(i) for each visited index, seeds included. Returns how
/// many indices were visited.
template <class Enter, class Visit>
size_t Flood(std::vector<size_t>& stack, int W, int H, bool eight, Enter enter, Visit visit) {
    size_t count = 0;
    while (!stack.empty()) {
        const size_t i = stack.back();
        stack.pop_back();
        ++count;
        visit(i);
        const int x = int(i % size_t(W)), y = int(i / size_t(W));
        for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
                if ((dx == 0 && dy == 0) || (!eight && dx != 0 && dy != 0))
                    continue;
                const int xx = x + dx, yy = y + dy;
                if (xx < 0 || yy < 0 || xx >= W || yy >= H)
                    continue;
                const size_t j = size_t(yy) * size_t(W) + size_t(xx);
                if (enter(j))
                    stack.push_back(j);
            }
    }
    return count;
}

/// The same without a visitor.
template <class Enter>
size_t Flood(std::vector<size_t>& stack, int W, int H, bool eight, Enter enter) {
    return Flood(stack, W, H, eight, enter, [](size_t) {});
}

}  // namespace screenlit
