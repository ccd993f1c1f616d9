#include "io/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "io/image_io.h"

namespace iic {

double round_tick_step(double range, int ticks) {
  if (!(range > 0) || !std::isfinite(range)) return 1;
  // The 1-2-5 step nearest (by ratio) to range / ticks: between about 2.5
  // and 6.3 ticks for 4 asked, never a single one.
  const double raw = range / std::max(1, ticks), decade = std::pow(10, std::floor(std::log10(raw)));
  double best = decade;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (std::abs(std::log(m * decade / raw)) < std::abs(std::log(best / raw))) best = m * decade;
  return best;
}

namespace {

std::string tick_text(double v, double step) {
  char buf[32];
  const int decimals = std::max(0, -int(std::floor(std::log10(step) + 1e-9)));
  std::snprintf(buf, sizeof buf, "%.*f", decimals, std::abs(v) < 0.5 * step ? 0.0 : v);
  return buf;
}

struct Tick {
  double at;  // in the plotted coordinate (log10 of the value on a log axis)
  std::string text;
};

// Round ticks over [lo, hi] (plotted coordinates): multiples of a 1-2-5
// step, or on a log axis the decades (with 2 and 5 between them when the
// range spans under two decades).
std::vector<Tick> axis_ticks(double lo, double hi, bool log) {
  std::vector<Tick> out;
  if (!log) {
    const double step = round_tick_step(hi - lo, 4);
    for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) out.push_back({v, tick_text(v, step)});
    return out;
  }
  if (hi - lo < 1) {  // under a decade: round values, at their log positions
    const double a = std::pow(10.0, lo), b = std::pow(10.0, hi), step = round_tick_step(b - a, 4);
    for (double v = std::ceil(a / step - 1e-9) * step; v <= b * (1 + 1e-9); v += step)
      if (v > 0) out.push_back({std::log10(v), tick_text(v, step)});
    return out;
  }
  const std::vector<double> mantissas = hi - lo >= 2 ? std::vector<double>{1} : std::vector<double>{1, 2, 5};
  char buf[32];
  for (int k = int(std::floor(lo)); k <= int(std::ceil(hi)); ++k)
    for (double m : mantissas) {
      const double at = k + std::log10(m);
      if (at < lo - 1e-9 || at > hi + 1e-9) continue;
      std::snprintf(buf, sizeof buf, "%g", m * std::pow(10.0, k));
      out.push_back({at, buf});
    }
  return out;
}

}  // namespace

namespace {
// A series of one point (a result, not a trace): a filled dot with a
// black rim, large enough to see over the lines, in the legend too.
void marker(cv::Mat& img, cv::Point p, const cv::Scalar& c) {
  cv::circle(img, p, 6, c, -1, cv::LINE_AA);
  cv::circle(img, p, 6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
}
}  // namespace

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
  const double pad = 0.05 * (y1 - y0), xpad = 0.03 * (x1 - x0);  // no point on the frame
  y0 -= pad, y1 += pad, x0 -= xpad, x1 += xpad;
  auto px = [&](double x) { return int(L + (tx(x) - x0) / (x1 - x0) * (W - L - R)); };
  auto py = [&](double y) { return int(H - B - (ty(y) - y0) / (y1 - y0) * (H - T - B)); };
  const cv::Scalar black(0, 0, 0), grey(200, 200, 200);
  cv::rectangle(img, {L, T}, {W - R, H - B}, black, 1);
  // Round ticks (decades on a log axis), their grid lines and values.
  for (const Tick& t : axis_ticks(x0, x1, opt.log_x)) {
    const int gx = int(L + (t.at - x0) / (x1 - x0) * (W - L - R));
    cv::line(img, {gx, T}, {gx, H - B}, grey, 1);
    cv::putText(img, t.text, {gx - 4 * int(t.text.size()), H - B + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv::LINE_AA);
  }
  for (const Tick& t : axis_ticks(y0, y1, opt.log_y)) {
    const int gy = int(H - B - (t.at - y0) / (y1 - y0) * (H - T - B));
    cv::line(img, {L, gy}, {W - R, gy}, grey, 1);
    cv::putText(img, t.text, {5, gy + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1, cv::LINE_AA);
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
      // Each series thinner than the one before, drawn over it: one that
      // lies on another (auto on the method it chose) leaves both visible.
      if (have) cv::line(img, prev, p, c, std::max(1, 4 - int(k)), cv::LINE_AA);
      else if (s.x.size() == 1) marker(img, p, c);
      prev = p, have = true;
    }
    const int ly = 40 + 18 * int(k) + 10;
    if (s.x.size() == 1) marker(img, {W - R - 190, ly - 4}, c);
    else cv::line(img, {W - R - 200, ly - 4}, {W - R - 180, ly - 4}, c, 2);
    cv::putText(img, s.name, {W - R - 175, ly}, cv::FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv::LINE_AA);
  }
  write_png_8u(path, img);
}

namespace {

// One panel into `canvas` at `origin`: the image scaled to fit `side`
// pixels, a frame, ticks and their values, the axis names, a scale bar.
void draw_axes_panel(cv::Mat& canvas, cv::Point origin, const AxesPanel& p, int side) {
  const cv::Scalar black(0, 0, 0), white(255, 255, 255);
  const double scale = double(side) / std::max(p.image.cols, p.image.rows);
  const int w = std::max(1, int(std::lround(p.image.cols * scale))), h = std::max(1, int(std::lround(p.image.rows * scale)));
  cv::Mat grey, shown;
  cv::resize(to_preview_8u(p.image), grey, cv::Size(w, h), 0, 0, cv::INTER_NEAREST);
  cv::cvtColor(grey, shown, cv::COLOR_GRAY2BGR);
  const cv::Point box(origin.x + 55, origin.y + 30);  // room for the title above, the y values left
  shown.copyTo(canvas(cv::Rect(box.x, box.y, w, h)));
  cv::rectangle(canvas, box - cv::Point(1, 1), box + cv::Point(w, h), black, 1);
  cv::putText(canvas, p.title, {origin.x + 55, origin.y + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.5, black, 1, cv::LINE_AA);
  // Axis values from 0 at the image's centre, in the panel's unit.
  const double half_x = 0.5 * p.image.cols * p.unit_per_px, half_y = 0.5 * p.image.rows * p.unit_per_px;
  const double step = round_tick_step(2 * std::min(half_x, half_y), 4);  // at least 2 ticks each side on the shorter axis
  const double px_per_unit = scale / p.unit_per_px;
  for (double v = -std::floor(half_x / step) * step; v <= half_x + 1e-9 * step; v += step) {
    const int x = box.x + int(std::lround(w / 2.0 + v * px_per_unit));
    cv::line(canvas, {x, box.y + h}, {x, box.y + h + 4}, black, 1);
    cv::putText(canvas, tick_text(v, step), {x - 10, box.y + h + 17}, cv::FONT_HERSHEY_SIMPLEX, 0.35, black, 1, cv::LINE_AA);
  }
  for (double v = -std::floor(half_y / step) * step; v <= half_y + 1e-9 * step; v += step) {
    const int y = box.y + int(std::lround(h / 2.0 - v * px_per_unit));  // +y up
    cv::line(canvas, {box.x - 5, y}, {box.x - 1, y}, black, 1);
    cv::putText(canvas, tick_text(v, step), {origin.x + 8, y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.35, black, 1, cv::LINE_AA);
  }
  cv::putText(canvas, p.x_name + " (" + p.unit + ")", {box.x + w / 2 - 20, box.y + h + 33}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
              black, 1, cv::LINE_AA);
  cv::putText(canvas, p.y_name + " (" + p.unit + ")", {box.x + w + 6, box.y + 10}, cv::FONT_HERSHEY_SIMPLEX, 0.4, black, 1,
              cv::LINE_AA);
  // Scale bar: the tick step, bottom right inside the image, white on the dark background.
  const int bar = int(std::lround(step * px_per_unit)), by = box.y + h - 8, bx1 = box.x + w - 8;
  if (bar > 4 && bar <= w / 3) {
    cv::rectangle(canvas, {bx1 - bar, by - 2}, {bx1, by}, white, cv::FILLED);
    cv::putText(canvas, tick_text(step, step) + " " + p.unit, {bx1 - bar, by - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.35, white, 1,
                cv::LINE_AA);
  }
}

}  // namespace

void write_axes_montage(const std::string& path, const std::vector<AxesPanel>& panels, int panel_px) {
  const int cell_w = panel_px + 110, cell_h = panel_px + 75;
  cv::Mat canvas(cell_h, cell_w * int(std::max<size_t>(1, panels.size())), CV_8UC3, cv::Scalar(255, 255, 255));
  for (size_t k = 0; k < panels.size(); ++k) draw_axes_panel(canvas, {int(k) * cell_w, 0}, panels[k], panel_px);
  write_png_8u(path, canvas);
}

}  // namespace iic
