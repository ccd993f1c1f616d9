#pragma once
// Minimal line plots as PNG (OpenCV drawing), for sweeps and error-vs-time.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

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

// The step of 1, 2 or 5 x 10^k nearest to range / ticks (by ratio).
double round_tick_step(double range, int ticks = 4);

// Images side by side, each with its title above it and axes in its own
// unit: ticks at round values from 0 at the image's centre, the axis names,
// and a scale bar of a round length.
struct AxesPanel {
  std::string title;
  cv::Mat image;           // CV_64FC1, row 0 at the top; drawn min..max
  double unit_per_px = 1;  // e.g. millimetres per pixel
  std::string unit = "px", x_name = "x", y_name = "y";
};
void write_axes_montage(const std::string& path, const std::vector<AxesPanel>& panels, int panel_px = 260);

}  // namespace iic
