// SPDX-License-Identifier: MIT
#include "screenlit/plot.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

// A nice tick step for a range: 1, 2 or 5 × 10^k giving about `n` ticks.
double TickStep(double range, int n) {
    const double raw = range / n, mag = std::pow(10.0, std::floor(std::log10(raw)));
    for (double m : {1.0, 2.0, 5.0, 10.0})
        if (m * mag >= raw)
            return m * mag;
    return 10 * mag;
}

const float kColours[][3] = {{0.12f, 0.47f, 0.71f}, {1.0f, 0.5f, 0.05f},  {0.17f, 0.63f, 0.17f},
                             {0.84f, 0.15f, 0.16f}, {0.58f, 0.4f, 0.74f}, {0.55f, 0.34f, 0.29f},
                             {0.89f, 0.47f, 0.76f}, {0.5f, 0.5f, 0.5f},   {0.74f, 0.74f, 0.13f}};

}  // namespace

void WriteLinePlot(const std::string& path, const PlotSpec& ps, const std::vector<PlotSeries>& series) {
    namespace IBA = OIIO::ImageBufAlgo;
    OIIO::ImageBuf img(OIIO::ImageSpec(ps.width, ps.height, 3, OIIO::TypeDesc::FLOAT));
    const float white[3] = {1, 1, 1}, black[3] = {0, 0, 0}, grey[3] = {0.85f, 0.85f, 0.85f};
    IBA::fill(img, white);
    double x0 = 1e300, x1 = -1e300, y1 = 0, ypos = 1e300;
    for (const PlotSeries& s : series)
        for (size_t i = 0; i < s.x.size(); ++i) {
            x0 = std::min(x0, s.x[i]);
            x1 = std::max(x1, s.x[i]);
            if (std::isfinite(s.y[i])) {
                y1 = std::max(y1, s.y[i]);
                if (s.y[i] > 0)
                    ypos = std::min(ypos, s.y[i]);
            }
        }
    for (double v : ps.vlines) {
        x0 = std::min(x0, v);
        x1 = std::max(x1, v);
    }
    if (!(x1 > x0)) {
        x0 -= 1;
        x1 += 1;
    }
    if (ps.ymax > 0)
        y1 = ps.ymax;
    if (!(y1 > 0))
        y1 = 1;
    const double ystep = TickStep(y1, 6), xstep = TickStep(x1 - x0, 9);
    y1 = std::ceil(y1 / ystep) * ystep;
    // Log axis: whole decades from below the smallest positive value to above the largest.
    const bool logy = ps.log_y && ypos < 1e300;
    double ly0 = 0, ly1 = 1;
    if (logy) {
        ly0 = std::floor(std::log10(ypos));
        ly1 = std::max(ly0 + 1, std::ceil(std::log10(std::max(y1, ypos))));
        y1 = std::pow(10.0, ly1);
    }
    x0 = std::floor(x0 / xstep) * xstep;
    x1 = std::ceil(x1 / xstep) * xstep;
    const int L = 90, R = ps.width - 190, T = 60, B = ps.height - 70;  // plot area; legend on the right
    auto px = [&](double x) { return int(std::lround(L + (x - x0) / (x1 - x0) * (R - L))); };
    auto py = [&](double y) {
        if (logy)
            return int(std::lround(B - (std::log10(std::max(y, std::pow(10.0, ly0))) - ly0) / (ly1 - ly0) * (B - T)));
        return int(std::lround(B - y / y1 * (B - T)));
    };
    const std::string font = "DejaVuSans";
    auto text = [&](int x, int y, const std::string& s, int size, const float* c, IBA::TextAlignX ax,
                    IBA::TextAlignY ay = IBA::TextAlignY::Baseline) {
        IBA::render_text(img, x, y, s, size, font, OIIO::cspan<float>(c, 3), ax, ay);
    };
    // Grid, ticks and labels.
    char buf[64];
    if (logy) {
        const float faint[3] = {0.93f, 0.93f, 0.93f};
        for (double e = ly0; e <= ly1 + 1e-9; e += 1) {
            const double y = std::pow(10.0, e);
            IBA::render_line(img, L, py(y), R, py(y), grey);
            std::snprintf(buf, sizeof buf, "%g", y);
            text(L - 8, py(y) + 5, buf, 15, black, IBA::TextAlignX::Right);
            if (e < ly1)
                for (double m : {2.0, 5.0}) {
                    IBA::render_line(img, L, py(m * y), R, py(m * y), faint);
                    std::snprintf(buf, sizeof buf, "%g", m * y);
                    text(L - 8, py(m * y) + 4, buf, 11, black, IBA::TextAlignX::Right);
                }
        }
    } else {
        for (double y = 0; y <= y1 + 1e-9; y += ystep) {
            IBA::render_line(img, L, py(y), R, py(y), grey);
            std::snprintf(buf, sizeof buf, "%g", y);
            text(L - 8, py(y) + 5, buf, 15, black, IBA::TextAlignX::Right);
        }
    }
    for (double x = x0; x <= x1 + 1e-9; x += xstep) {
        IBA::render_line(img, px(x), B, px(x), B + 6, black);
        std::snprintf(buf, sizeof buf, "%g", x);
        text(px(x), B + 24, buf, 15, black, IBA::TextAlignX::Center);
    }
    IBA::render_box(img, L, T, R, B, black);
    for (double v : ps.vlines)
        for (int y = T; y < B; y += 12)
            IBA::render_line(img, px(v), y, px(v), std::min(B, y + 6), black);
    text((L + R) / 2, 26, ps.title, 18, black, IBA::TextAlignX::Center);
    text((L + R) / 2, ps.height - 20, ps.xlabel, 17, black, IBA::TextAlignX::Center);
    text(12, T - 10, ps.ylabel + (logy ? " (log scale)" : ""), 16, black, IBA::TextAlignX::Left);
    // Series: lines with dots; a legend entry each.
    for (size_t k = 0; k < series.size(); ++k) {
        const float* c = kColours[k % (sizeof kColours / sizeof kColours[0])];
        const PlotSeries& s = series[k];
        for (size_t i = 0; i < s.x.size(); ++i) {
            if (!std::isfinite(s.y[i]))
                continue;
            const int X = px(s.x[i]), Y = py(std::min(s.y[i], y1));
            IBA::render_box(img, X - 3, Y - 3, X + 3, Y + 3, OIIO::cspan<float>(c, 3), true);
            if (i + 1 < s.x.size() && std::isfinite(s.y[i + 1]))
                for (int d = -1; d <= 1; ++d)  // 3 px wide
                    IBA::render_line(img, X, Y + d, px(s.x[i + 1]), py(std::min(s.y[i + 1], y1)) + d, OIIO::cspan<float>(c, 3));
        }
        const int ly = T + 20 + int(k) * 26;
        IBA::render_box(img, R + 20, ly - 8, R + 44, ly - 4, OIIO::cspan<float>(c, 3), true);
        text(R + 52, ly, s.name, 16, black, IBA::TextAlignX::Left);
    }
    StagedFile f(path, true);
    if (!img.write(f.Path(), OIIO::TypeDesc::UINT8))
        throw Error(path + ": cannot write plot: " + img.geterror());
    f.Commit();
}

}  // namespace screenlit
