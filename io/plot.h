#pragma once
// Minimal line plots as PNG (OpenCV drawing), for sweeps and error-vs-time.
#include <string>
#include <vector>

namespace iic {

struct PlotSeries {
  std::string name;
  std::vector<double> x, y;  // non-finite points are skipped
};

struct PlotOptions {
  std::string title, xlabel, ylabel;
  bool log_x = false, log_y = false;
  int width = 720, height = 460;
};

void write_line_plot(const std::string& path, const std::vector<PlotSeries>& series, const PlotOptions& opt);

}  // namespace iic
