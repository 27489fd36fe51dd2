// SPDX-License-Identifier: MIT
// screenlit — line plots written as PNG (error against zenith angle, RMSE against
// samples), drawn with OpenImageIO's ImageBufAlgo (lines, boxes, FreeType text).
#pragma once

#include <string>
#include <vector>

namespace screenlit {

struct PlotSeries {
    std::string name;
    std::vector<double> x, y;  ///< NaN y values are gaps
};

struct PlotSpec {
    std::string title, xlabel, ylabel;
    int width = 1000, height = 620;
    std::vector<double> vlines;  ///< dashed vertical markers (e.g. the fitted cone)
    double ymax = 0.0;           ///< 0 = from the data
    bool log_y = false;          ///< logarithmic y axis (decades), for errors spanning orders of magnitude
};

/// Writes the plot atomically. Throws Error naming the file.
void WriteLinePlot(const std::string& path, const PlotSpec& spec, const std::vector<PlotSeries>& series);

}  // namespace screenlit
