#include "physics/glyphs.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "physics/drawn_objects.h"

namespace iic {

namespace {
using Stroke = std::vector<cv::Point2d>;  // polyline in unit coordinates (0..1, y down)

std::vector<Stroke> strokes_of(const std::string& name) {
  if (name == "latin-F") return {{{0.2, 0.0}, {0.2, 1.0}}, {{0.2, 0.0}, {0.85, 0.0}}, {{0.2, 0.45}, {0.7, 0.45}}};
  if (name == "latin-N") return {{{0.15, 1.0}, {0.15, 0.0}, {0.85, 1.0}, {0.85, 0.0}}};
  if (name == "latin-R")
    return {{{0.2, 1.0}, {0.2, 0.0}, {0.65, 0.0}, {0.8, 0.12}, {0.8, 0.38}, {0.65, 0.5}, {0.2, 0.5}}, {{0.5, 0.5}, {0.85, 1.0}}};
  if (name == "latin-5")
    return {{{0.8, 0.0}, {0.25, 0.0}, {0.2, 0.45}, {0.6, 0.42}, {0.8, 0.6}, {0.8, 0.85}, {0.6, 1.0}, {0.2, 0.95}}};
  if (name == "greek-lambda") return {{{0.15, 1.0}, {0.5, 0.35}}, {{0.25, 0.0}, {0.85, 1.0}}};
  if (name == "greek-sigma") return {{{0.85, 0.0}, {0.15, 0.0}, {0.55, 0.5}, {0.15, 1.0}, {0.85, 1.0}}};
  if (name == "cyrillic-zhe")
    return {{{0.5, 0.0}, {0.5, 1.0}}, {{0.1, 0.0}, {0.5, 0.5}, {0.1, 1.0}}, {{0.9, 0.0}, {0.5, 0.5}, {0.9, 1.0}}};
  if (name == "cjk-wang")
    return {{{0.1, 0.05}, {0.9, 0.05}}, {{0.2, 0.5}, {0.8, 0.5}}, {{0.05, 0.95}, {0.95, 0.95}}, {{0.5, 0.05}, {0.5, 0.95}}};
  if (name == "cjk-zhong")
    return {{{0.15, 0.25}, {0.85, 0.25}, {0.85, 0.7}, {0.15, 0.7}, {0.15, 0.25}}, {{0.5, 0.0}, {0.5, 1.0}}};
  if (name == "hebrew-shin")
    return {{{0.1, 0.0}, {0.25, 1.0}, {0.9, 1.0}, {0.9, 0.0}}, {{0.5, 0.0}, {0.55, 0.8}}, {{0.2, 0.4}, {0.55, 0.6}}};
  return {};
}
// Twelve points of unit brightness at fixed, irregular places in the
// span (a sparse object: the case where phase retrieval is easiest for HIO).
cv::Mat point_cloud(int size, double span, double off) {
  static const double where[12][2] = {{0.05, 0.10}, {0.30, 0.02}, {0.62, 0.15}, {0.95, 0.05}, {0.12, 0.45}, {0.48, 0.38},
                                      {0.80, 0.52}, {0.02, 0.85}, {0.35, 0.70}, {0.58, 0.95}, {0.90, 0.88}, {0.70, 0.30}};
  cv::Mat img = cv::Mat::zeros(size, size, CV_64F);
  for (const auto& p : where) img.at<double>(int(off + p[1] * (span - 1)), int(off + p[0] * (span - 1))) = 1.0;
  return img;
}

// A grey, smoothly textured disc: albedo 0.35-0.85 varying over a few
// pixels inside, an anti-aliased rim (a grey-level object, unlike the
// binary strokes).
cv::Mat grey_disc(int size, double span, double off) {
  cv::Mat img = cv::Mat::zeros(size, size, CV_64F);
  const double c = off + span / 2.0 - 0.5, r = span / 2.0;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const double dx = x - c, dy = y - c, d = std::sqrt(dx * dx + dy * dy);
      const double inside = std::clamp(r - d + 0.5, 0.0, 1.0);
      const double texture = 0.6 + 0.15 * std::sin(0.9 * x + 0.4 * y) + 0.1 * std::cos(0.5 * x - 0.8 * y);
      img.at<double>(y, x) = inside * texture;
    }
  return img;
}

// A binary letter with two glints of its own brightness beside it (unlike
// N-glint's one bright glint, which dominates any image error).
cv::Mat with_glints(cv::Mat img) {
  const int n = img.rows;
  img.at<double>(1, n - 2) = 1.0;
  img.at<double>(n - 2, 1) = 1.0;
  return img;
}

}  // namespace

cv::Point glint_position(int size) { return {std::max(1, size / 32), std::max(1, size / 32)}; }

const std::vector<std::string>& glyph_names() {
  static const std::vector<std::string> names = {"latin-F",      "latin-N",   "latin-R",   "latin-5",
                                                 "greek-lambda", "greek-sigma", "cyrillic-zhe", "cjk-wang",
                                                 "cjk-zhong",    "hebrew-shin", "two-points", "N-glint",
                                                 "points-12",    "grey-disc", "F-glints"};
  return names;
}

std::string object_names_text() {
  std::string all;
  for (const auto& n : glyph_names()) all += (all.empty() ? "" : ", ") + n;
  return all + ", or drawn-FAMILY-SEED with FAMILY one of glyph, points, texture, bars, glints, parts";
}

cv::Mat render_glyph(const std::string& name, int size, double fill) {
  if (size < 4) throw InputError("glyph size must be >= 4 pixels, got " + std::to_string(size));
  std::string family;
  uint64_t seed = 0;
  if (parse_drawn_name(name, family, seed)) return draw_object(family, seed, size);
  cv::Mat img = cv::Mat::zeros(size, size, CV_64F);
  // With a glint the letter sits in the far corner, half the grid wide, so its
  // holographic copy lands clear of the letter's own autocorrelation.
  const bool glint_scene = name == "N-glint";
  const double span = glint_scene ? 0.5 * size : fill * size;
  const double off = glint_scene ? 0.45 * size : (size - span) / 2.0;
  if (name == "two-points") {
    img.at<double>(int(off), int(off)) = 1.0;
    img.at<double>(int(off + span * 0.6), int(off + span * 0.9)) = 1.0;
    return img;
  }
  if (name == "points-12") return point_cloud(size, span, off);
  if (name == "grey-disc") return grey_disc(size, span, off);
  if (name == "F-glints") return with_glints(render_glyph("latin-F", size, 0.6 * fill / 0.7));
  auto strokes = strokes_of(glint_scene ? "latin-N" : name);
  if (strokes.empty()) {
    throw InputError("unknown glyph '" + name + "' (known: " + object_names_text() + ")");
  }
  // Draw at 8x with anti-aliasing, then area-average down: smooth strokes.
  const int up = 8, big = size * up;
  cv::Mat canvas = cv::Mat::zeros(big, big, CV_8U);
  const int thick = std::max(up, int(std::round(span * up / 8.0)));
  for (const auto& s : strokes) {
    std::vector<cv::Point> pts;
    for (const auto& p : s) pts.emplace_back(int((off + p.x * span) * up), int((off + p.y * span) * up));
    cv::polylines(canvas, pts, false, cv::Scalar(255), thick, cv::LINE_AA);
  }
  cv::Mat small;
  cv::resize(canvas, small, cv::Size(size, size), 0, 0, cv::INTER_AREA);
  small.convertTo(img, CV_64F, 1.0 / 255.0);
  if (glint_scene) {
    // A point reflector far from the letter, as bright as half the
    // letter's total albedo: the cross term glint x letter is a copy of the
    // letter directly in the autocorrelation (paper Fig. 6).
    img.at<double>(glint_position(size).y, glint_position(size).x) = std::max(1.0, cv::sum(img)[0] / 2);
  }
  return img;
}

}  // namespace iic
