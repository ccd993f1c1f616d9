#include "physics/rectify.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "io/error.h"
#include "physics/imaging_operator.h"

namespace iic {

namespace {

constexpr int kMaxSide = 4096;

// Intensity centroid (column, row) of the positive part: the reference point.
cv::Point2d centroid(const cv::Mat& a) {
  double m = 0, mc = 0, mr = 0;
  for (int r = 0; r < a.rows; ++r)
    for (int c = 0; c < a.cols; ++c) {
      const double v = std::max(0.0, a.at<double>(r, c));
      m += v, mc += v * c, mr += v * r;
    }
  if (!(m > 0)) return {(a.cols - 1) / 2.0, (a.rows - 1) / 2.0};
  return {mc / m, mr / m};
}

// The exact map with its validity: false where the image direction has no
// real n-hat (1 - l^2 - m^2 < 0), which map_point_exact clips.
bool exact_point(const Scene& s, double x, double y, Eigen::Vector2d& uv) {
  const Eigen::Vector3d p = s.R * Eigen::Vector3d(x, y, 0.0) + s.t;
  const Eigen::Vector3d d = p / p.norm() - s.t / s.t.norm();
  if (d.x() * d.x() + d.y() * d.y() > 1.0) return false;
  uv = map_point_exact(s, x, y);
  return true;
}

double bilinear(const cv::Mat& a, double col, double row) {
  const int c0 = int(std::floor(col)), r0 = int(std::floor(row));
  const double fc = col - c0, fr = row - r0;
  auto at = [&](int r, int c) { return a.at<double>(std::clamp(r, 0, a.rows - 1), std::clamp(c, 0, a.cols - 1)); };
  return (1 - fr) * ((1 - fc) * at(r0, c0) + fc * at(r0, c0 + 1)) + fr * ((1 - fc) * at(r0 + 1, c0) + fc * at(r0 + 1, c0 + 1));
}

// The reconstruction at the point (x, y) of the object plane, through the
// map. Point sampling: averaging over each pixel's footprint blurs a binary
// object a second time (predict_image's splat already spreads each point
// over 2 x 2 pixels) and measured further from the albedo (0.11 against 0.05
// on the round trip of tests/test_imaging_operator.cpp).
struct PixelSample {
  double value = 0;
  bool outside = false, beyond_validity = false;
};
PixelSample sample_point(const Scene& s, const cv::Mat& recon, const cv::Point2d& centre, const Eigen::Matrix2d& J,
                         bool exact, double x, double y) {
  Eigen::Vector2d uv;
  if (!exact) uv = J * Eigen::Vector2d(x, y);
  else if (!exact_point(s, x, y, uv)) return {0, false, true};
  const double col = centre.x + uv.x(), row = centre.y - uv.y();  // rows grow downwards, v upwards
  if (col < -0.5 || row < -0.5 || col > recon.cols - 0.5 || row > recon.rows - 0.5) return {0, true, false};
  return {bilinear(recon, col, row), false, false};
}

// Half-extents (metres) of the reconstruction's preimage through the first
// order: its corners, relative to the reference point, through J^-1.
Eigen::Vector2d preimage_half_extent(const Eigen::Matrix2d& J, const cv::Mat& recon, const cv::Point2d& centre) {
  const Eigen::Matrix2d Jinv = J.inverse();
  Eigen::Vector2d h(0, 0);
  for (double col : {-0.5, recon.cols - 0.5})
    for (double row : {-0.5, recon.rows - 0.5}) {
      const Eigen::Vector2d xy = Jinv * Eigen::Vector2d(col - centre.x, centre.y - row);
      h = h.cwiseMax(xy.cwiseAbs());
    }
  return h;
}

// Extents (metres) of the pixels above `level` x the peak.
void measure_extent(Rectified& out, double level) {
  double peak;
  cv::minMaxLoc(out.image, nullptr, &peak);
  if (!(peak > 0)) return;
  int c0 = out.image.cols, c1 = -1, r0 = out.image.rows, r1 = -1;
  for (int r = 0; r < out.image.rows; ++r)
    for (int c = 0; c < out.image.cols; ++c)
      if (out.image.at<double>(r, c) >= level * peak)
        c0 = std::min(c0, c), c1 = std::max(c1, c), r0 = std::min(r0, r), r1 = std::max(r1, r);
  out.extent_x_m = (c1 - c0 + 1) * out.pitch_m;
  out.extent_y_m = (r1 - r0 + 1) * out.pitch_m;
}

}  // namespace

void RectifyOptions::validate() const {
  if (!(pitch_m >= 0) || !std::isfinite(pitch_m)) throw InputError("rectify pitch: expected metres per pixel > 0 (0: automatic)");
  if (!(extent_level > 0 && extent_level < 1)) throw InputError("rectify extent_level: expected a fraction in (0, 1)");
}

namespace {

// A point's image (a glint's): the centroid of the pixels above half the
// peak connected to the brightest one, each weighted by its excess over
// that half. A point is spread over a few pixels by the map and the
// resampling, and the brightest of them alone is off by up to a pixel;
// the half-maximum cut leaves out the dimmer object around it.
cv::Point2d brightest_point(const cv::Mat& a) {
  cv::Point peak;
  double top = 0;
  cv::minMaxLoc(a, nullptr, &top, nullptr, &peak);
  const double half = 0.5 * top;
  cv::Mat seen = cv::Mat::zeros(a.size(), CV_8U);
  std::vector<cv::Point> todo{peak};
  seen.at<uchar>(peak) = 1;
  double sum = 0, sc = 0, sr = 0;
  while (!todo.empty()) {
    const cv::Point p = todo.back();
    todo.pop_back();
    const double w = a.at<double>(p) - half;
    sum += w, sc += w * p.x, sr += w * p.y;
    for (const cv::Point d : {cv::Point(1, 0), cv::Point(-1, 0), cv::Point(0, 1), cv::Point(0, -1)}) {
      const cv::Point q = p + d;
      if (q.x < 0 || q.y < 0 || q.x >= a.cols || q.y >= a.rows || seen.at<uchar>(q) || !(a.at<double>(q) > half)) continue;
      seen.at<uchar>(q) = 1;
      todo.push_back(q);
    }
  }
  return sum > 0 ? cv::Point2d(sc / sum, sr / sum) : cv::Point2d(peak);
}

// The object's reference point in the reconstruction (column, row): as
// given; else from the glint (its image is the brightest point, and the
// reference point lies the glint's image offset away: col = peak - u,
// row = peak + v, rows growing downwards); else the intensity centroid,
// rounded to a pixel (the shift is unknown anyway, and on a whole pixel a
// frontal scene samples the reconstruction at its own pixels).
cv::Point2d reference_point(const Scene& s, const cv::Mat& recon, const RectifyOptions& opt) {
  if (opt.reference_px.x >= 0) return opt.reference_px;
  if (opt.glint_m) {
    const cv::Point2d peak = brightest_point(recon);
    const Eigen::Vector2d uv = opt.exact ? map_point_exact(s, opt.glint_m->x, opt.glint_m->y)
                                         : map_point_first_order(s, opt.glint_m->x, opt.glint_m->y);
    return {peak.x - uv.x(), peak.y + uv.y()};
  }
  const cv::Point2d c = centroid(recon);
  return {std::round(c.x), std::round(c.y)};
}

}  // namespace

Rectified rectify(const Scene& s, const cv::Mat& recon, const RectifyOptions& opt) {
  s.validate();
  opt.validate();
  if (recon.empty() || recon.type() != CV_64FC1) throw InputError("rectify: expected a non-empty single-channel reconstruction");
  const Resolution res = resolution(s);
  for (const auto& [name, axis] : {std::pair{"x", res.x}, std::pair{"y", res.y}})
    if (!axis.resolvable)
      throw InputError(std::string("scene: the pose shows the object's ") + name +
                       " axis edge-on (brace term 0): nothing along it to map back");
  const Eigen::Matrix2d J = res.jacobian_px_per_m;
  if (!(std::abs(J.determinant()) > 0)) throw InputError("scene: the imaging operator is singular for this pose");
  Rectified out;
  out.dx_m = res.x.d_m, out.dy_m = res.y.d_m;
  out.centre_px = reference_point(s, recon, opt);
  if (opt.glint_m && opt.reference_px.x < 0)
    out.notes.push_back("reference point from the glint at (" + std::to_string(1e3 * opt.glint_m->x) + ", " +
                        std::to_string(1e3 * opt.glint_m->y) + ") mm, taken as the brightest point");
  // One reconstruction pixel spans 1 / sigma metres along J's direction of
  // largest stretch: a finer pitch adds nothing, a coarser one loses detail.
  const double sigma_max = Eigen::JacobiSVD<Eigen::Matrix2d>(J).singularValues()(0);
  out.pitch_m = opt.pitch_m > 0 ? opt.pitch_m : 1.0 / sigma_max;
  const Eigen::Vector2d h = preimage_half_extent(J, recon, out.centre_px);
  // Odd: the reference point at a pixel centre, so that a frontal scene
  // samples the reconstruction at its own pixels. Even (corner_reference):
  // on a pixel corner, where predict_image puts an even albedo's centre, so
  // that a reconstruction registered onto such a prediction is sampled at
  // the albedo's pixel centres (the other phase samples between them:
  // registered error 0.34 against 0.05 on the CLI test's F).
  const int odd = opt.corner_reference ? 0 : 1;
  const double cols = 2 * std::ceil(h.x() / out.pitch_m + 0.5 * (1 - odd)) + odd,
               rows = 2 * std::ceil(h.y() / out.pitch_m + 0.5 * (1 - odd)) + odd;
  if (cols > kMaxSide || rows > kMaxSide)
    throw InputError("rectify: the object plane would be " + std::to_string(long(cols)) + " x " + std::to_string(long(rows)) +
                     " px at this pitch; choose a coarser --pitch");
  out.image = cv::Mat::zeros(int(rows), int(cols), CV_64F);
  const double cx = (cols - 1) / 2, cy = (rows - 1) / 2;
  long outside = 0;
  for (int r = 0; r < out.image.rows; ++r)
    for (int c = 0; c < out.image.cols; ++c) {
      const PixelSample v = sample_point(s, recon, out.centre_px, J, opt.exact, (c - cx) * out.pitch_m, (cy - r) * out.pitch_m);
      if (v.beyond_validity) ++out.beyond_validity;
      else if (v.outside) ++outside;
      else out.image.at<double>(r, c) = v.value;
    }
  out.outside_fraction = double(outside) / double(out.image.total());
  measure_extent(out, opt.extent_level);
  if (res.x.mirrored || res.y.mirrored)
    out.notes.push_back(std::string("the reconstruction shows the object's ") + (res.x.mirrored ? "x" : "y") +
                        " axis mirrored (brace term < 0); the rectified image undoes it");
  if (out.beyond_validity > 0)
    out.notes.push_back(std::to_string(out.beyond_validity) + " object-plane points have no real image direction (Eq. 8); left 0");
  return out;
}

}  // namespace iic
