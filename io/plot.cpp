#include "io/plot.h"

#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "io/image_io.h"

namespace iic {

void write_line_plot(const std::string& path, const std::vector<PlotSeries>& series, const PlotOptions& opt) {
  // The legend sits above the plot box, one row per series, clear of the lines.
  const int W = opt.width, H = opt.height, L = 80, R = 20, T = 40 + 18 * int(series.size()), B = 60;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  auto tx = [&](double v) { return opt.log_x ? std::log10(v) : v; };
  auto ty = [&](double v) { return opt.log_y ? std::log10(v) : v; };
  auto ok = [&](double x, double y) {
    return std::isfinite(x) && std::isfinite(y) && (!opt.log_x || x > 0) && (!opt.log_y || y > 0);
  };
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i)
      if (ok(s.x[i], s.y[i])) {
        x0 = std::min(x0, tx(s.x[i])), x1 = std::max(x1, tx(s.x[i]));
        y0 = std::min(y0, ty(s.y[i])), y1 = std::max(y1, ty(s.y[i]));
      }
  if (x0 > x1) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  const double pad = 0.05 * (y1 - y0);
  y0 -= pad, y1 += pad;
  auto px = [&](double x) { return int(L + (tx(x) - x0) / (x1 - x0) * (W - L - R)); };
  auto py = [&](double y) { return int(H - B - (ty(y) - y0) / (y1 - y0) * (H - T - B)); };
  const cv::Scalar black(0, 0, 0), grey(200, 200, 200);
  cv::rectangle(img, {L, T}, {W - R, H - B}, black, 1);
  char buf[64];
  for (int k = 0; k <= 4; ++k) {
    const double fx = x0 + (x1 - x0) * k / 4, fy = y0 + (y1 - y0) * k / 4;
    const int gx = int(L + double(k) / 4 * (W - L - R)), gy = int(H - B - double(k) / 4 * (H - T - B));
    cv::line(img, {gx, T}, {gx, H - B}, grey, 1);
    cv::line(img, {L, gy}, {W - R, gy}, grey, 1);
    std::snprintf(buf, sizeof buf, "%.3g", opt.log_x ? std::pow(10, fx) : fx);
    cv::putText(img, buf, {gx - 20, H - B + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv::LINE_AA);
    std::snprintf(buf, sizeof buf, "%.3g", opt.log_y ? std::pow(10, fy) : fy);
    cv::putText(img, buf, {5, gy + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv::LINE_AA);
  }
  cv::putText(img, opt.title, {L, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.55, black, 1, cv::LINE_AA);
  cv::putText(img, opt.xlabel + (opt.log_x ? " (log)" : ""), {W / 2 - 60, H - 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, black, 1,
              cv::LINE_AA);
  cv::putText(img, opt.ylabel + (opt.log_y ? " (log)" : ""), {5, T - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1,
              cv::LINE_AA);
  static const cv::Scalar colours[] = {{200, 80, 0}, {0, 100, 230}, {40, 160, 40}, {160, 0, 160}, {0, 160, 200}, {90, 90, 90}};
  for (size_t k = 0; k < series.size(); ++k) {
    const auto& s = series[k];
    const cv::Scalar c = colours[k % 6];
    bool have = false;
    cv::Point prev;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!ok(s.x[i], s.y[i])) continue;
      const cv::Point p(px(s.x[i]), py(s.y[i]));
      if (have) cv::line(img, prev, p, c, 2, cv::LINE_AA);
      else if (s.x.size() == 1) cv::circle(img, p, 3, c, -1);
      prev = p, have = true;
    }
    const int ly = 40 + 18 * int(k) + 10;
    cv::line(img, {W - R - 200, ly - 4}, {W - R - 180, ly - 4}, c, 2);
    cv::putText(img, s.name, {W - R - 175, ly}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv::LINE_AA);
  }
  write_png_8u(path, img);
}

}  // namespace iic
