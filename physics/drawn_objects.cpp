#include "physics/drawn_objects.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "physics/glyphs.h"

namespace iic {

namespace {

using Rng = std::mt19937_64;

double uniform(Rng& g, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); }
int uniform_int(Rng& g, int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(g); }

// The stroke glyphs (not the point and texture objects of glyph_names).
std::vector<std::string> stroke_glyphs() {
  std::vector<std::string> s;
  for (const auto& n : glyph_names())
    if (n != "two-points" && n != "points-12" && n != "grey-disc" && n != "N-glint" && n != "F-glints") s.push_back(n);
  return s;
}

// A random stroke glyph `side` px wide, placed at (r0, c0) into `img` (clipped).
void paste_glyph(cv::Mat& img, Rng& g, int side, int r0, int c0) {
  const auto names = stroke_glyphs();
  const cv::Mat glyph = render_glyph(names[size_t(uniform_int(g, 0, int(names.size()) - 1))], side, uniform(g, 0.6, 0.95));
  const cv::Rect dst = cv::Rect(c0, r0, side, side) & cv::Rect(0, 0, img.cols, img.rows);
  if (dst.area() == 0) return;
  cv::Mat roi = img(dst);
  cv::max(roi, glyph(cv::Rect(dst.x - c0, dst.y - r0, dst.width, dst.height)), roi);
}

cv::Mat glyph(Rng& g, int n) {
  cv::Mat img = cv::Mat::zeros(n, n, CV_64F);
  const int side = uniform_int(g, std::max(6, n / 3), n);
  paste_glyph(img, g, side, uniform_int(g, 0, n - side), uniform_int(g, 0, n - side));
  return img;
}

cv::Mat points(Rng& g, int n) {
  cv::Mat img = cv::Mat::zeros(n, n, CV_64F);
  const int count = uniform_int(g, 3, std::min(50, n * n / 4));
  for (int k = 0; k < count; ++k) img.at<double>(uniform_int(g, 0, n - 1), uniform_int(g, 0, n - 1)) = uniform(g, 0.1, 1.0);
  return img;
}

cv::Mat texture(Rng& g, int n) {
  cv::Mat noise(n, n, CV_64F);
  for (int r = 0; r < n; ++r)
    for (int c = 0; c < n; ++c) noise.at<double>(r, c) = uniform(g, 0, 1);
  const double blur = uniform(g, 0.7, 2.5);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), blur);
  cv::normalize(noise, noise, 0.2, 1.0, cv::NORM_MINMAX);
  cv::Mat shape = cv::Mat::zeros(n, n, CV_8U);
  const cv::Size axes(uniform_int(g, std::max(2, n / 6), n / 2 - 1), uniform_int(g, std::max(2, n / 6), n / 2 - 1));
  cv::ellipse(shape, cv::Point(n / 2, n / 2), axes, uniform(g, 0, 180), 0, 360, cv::Scalar(1), cv::FILLED);
  cv::Mat img = cv::Mat::zeros(n, n, CV_64F);
  noise.copyTo(img, shape);
  return img;
}

cv::Mat bars(Rng& g, int n) {
  const int big = 4 * n, count = uniform_int(g, 2, 5);
  const int width = std::max(4, uniform_int(g, big / 24, big / (2 * count + 1))), pitch = 2 * width;
  const int length = uniform_int(g, big / 3, big - 8);
  cv::Mat canvas = cv::Mat::zeros(big, big, CV_64F);
  const int x0 = (big - count * pitch) / 2, y0 = (big - length) / 2;
  for (int k = 0; k < count; ++k) cv::rectangle(canvas, cv::Rect(x0 + k * pitch, y0, width, length), cv::Scalar(1.0), cv::FILLED);
  const cv::Mat rot = cv::getRotationMatrix2D(cv::Point2f(big / 2.f, big / 2.f), uniform(g, 0, 180), 1.0);
  cv::warpAffine(canvas, canvas, rot, canvas.size(), cv::INTER_LINEAR);
  cv::Mat img;
  cv::resize(canvas, img, cv::Size(n, n), 0, 0, cv::INTER_AREA);
  return img;
}

cv::Mat glints(Rng& g, int n) {
  cv::Mat img = cv::Mat::zeros(n, n, CV_64F);
  const int side = uniform_int(g, std::max(6, n / 4), std::max(6, n / 2));
  const int r0 = uniform_int(g, 0, n - side), c0 = uniform_int(g, 0, n - side);
  paste_glyph(img, g, side, r0, c0);
  const int count = uniform_int(g, 1, 2);
  for (int k = 0; k < count; ++k) {
    // Far from the glyph: in the part of the grid the glyph leaves free.
    int r, c, tries = 0;
    do {
      r = uniform_int(g, 0, n - 1), c = uniform_int(g, 0, n - 1);
    } while (++tries < 1000 && r >= r0 - side / 2 && r < r0 + side + side / 2 && c >= c0 - side / 2 && c < c0 + side + side / 2);
    img.at<double>(r, c) = uniform(g, 0.05, 0.5);
  }
  return img;
}

cv::Mat parts(Rng& g, int n) {
  cv::Mat img = cv::Mat::zeros(n, n, CV_64F);
  const int count = uniform_int(g, 2, 3), side = std::max(4, n / (count + 1));
  for (int k = 0; k < count; ++k) {
    const int r0 = uniform_int(g, 0, n - side), c0 = uniform_int(g, 0, n - side);
    if (uniform(g, 0, 1) < 0.5) {
      paste_glyph(img, g, side, r0, c0);
    } else {
      cv::Mat roi = img(cv::Rect(c0, r0, side, side));
      cv::circle(roi, cv::Point(side / 2, side / 2), std::max(1, side / 3), cv::Scalar(uniform(g, 0.3, 1.0)), cv::FILLED);
    }
  }
  return img;
}

}  // namespace

const std::vector<std::string>& drawn_families() {
  static const std::vector<std::string> f = {"glyph", "points", "texture", "bars", "glints", "parts"};
  return f;
}

cv::Mat draw_object(const std::string& family, uint64_t seed, int size) {
  if (size < 8) throw InputError("a drawn object needs a grid of at least 8 px, got " + std::to_string(size));
  // One stream per (family, seed): the families do not share draws.
  uint64_t h = 1469598103934665603ull;  // FNV-1a of the family: the same on every platform
  for (const char c : family) h = (h ^ uint64_t(static_cast<unsigned char>(c))) * 1099511628211ull;
  Rng g(seed * 0x9E3779B97F4A7C15ull + h);
  cv::Mat img;
  if (family == "glyph") img = glyph(g, size);
  else if (family == "points") img = points(g, size);
  else if (family == "texture") img = texture(g, size);
  else if (family == "bars") img = bars(g, size);
  else if (family == "glints") img = glints(g, size);
  else if (family == "parts") img = parts(g, size);
  else throw InputError("unknown object family '" + family + "' (known: glyph, points, texture, bars, glints, parts)");
  if (cv::countNonZero(img > 0) == 0) img.at<double>(size / 2, size / 2) = 1.0;  // never empty
  return img;
}

bool parse_drawn_name(const std::string& name, std::string& family, uint64_t& seed) {
  if (name.rfind("drawn-", 0) != 0) return false;
  const size_t dash = name.rfind('-');
  if (dash <= 5 || dash + 1 >= name.size()) return false;
  const std::string digits = name.substr(dash + 1);
  if (!std::all_of(digits.begin(), digits.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
    return false;
  if (digits.size() > 18) return false;
  family = name.substr(6, dash - 6);
  seed = std::stoull(digits);
  return true;
}

}  // namespace iic
