#include "physics/predict.h"

#include <cmath>
#include <sstream>

#include "io/error.h"
#include "physics/imaging_operator.h"

namespace iic {

Prediction predict_image(const Scene& s, const cv::Mat& albedo, double pitch_m, const PredictOptions& opt) {
  s.validate();
  if (albedo.empty() || albedo.type() != CV_64FC1) throw InputError("albedo: expected a non-empty single-channel image");
  if (!(pitch_m > 0)) throw InputError("pitch: must be > 0 (metres per albedo pixel)");
  if (opt.supersample < 1) throw InputError("supersample: must be >= 1");
  const int ss = opt.supersample;
  const double cx = (albedo.cols - 1) / 2.0, cy = (albedo.rows - 1) / 2.0;
  auto map = [&](double x, double y) { return opt.exact ? map_point_exact(s, x, y) : map_point_first_order(s, x, y); };

  Prediction out;
  const double half_diag = 0.5 * pitch_m * std::hypot(albedo.cols, albedo.rows);
  if (half_diag > 0.1 * s.t.norm()) {
    std::ostringstream m;
    m << "object half-diagonal " << half_diag << " m exceeds 10% of |t| = " << s.t.norm()
      << " m: the first-order operator (Eq. 7) is inaccurate there; use the exact map";
    out.warnings.push_back(m.str());
  }

  // Extent of the non-zero albedo (pixel corners mapped).
  double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
  for (int r = 0; r < albedo.rows; ++r)
    for (int c = 0; c < albedo.cols; ++c) {
      if (albedo.at<double>(r, c) == 0.0) continue;
      for (int k = 0; k < 4; ++k) {
        const double x = (c - cx + (k & 1 ? 0.5 : -0.5)) * pitch_m;
        const double y = (cy - r + (k & 2 ? 0.5 : -0.5)) * pitch_m;
        const Eigen::Vector2d uv = map(x, y);
        umin = std::min(umin, uv.x()), umax = std::max(umax, uv.x());
        vmin = std::min(vmin, uv.y()), vmax = std::max(vmax, uv.y());
      }
    }
  if (umin > umax) {
    out.image = cv::Mat::zeros(opt.grid > 0 ? opt.grid : 8, opt.grid > 0 ? opt.grid : 8, CV_64F);
    out.warnings.push_back("albedo is all zero");
    return out;
  }
  out.extent_u_px = umax - umin;
  out.extent_v_px = vmax - vmin;
  const double reach = std::max({std::abs(umin), std::abs(umax), std::abs(vmin), std::abs(vmax)});
  const int grid = opt.grid > 0 ? opt.grid : std::max(8, 2 * int(std::ceil(reach)) + 4);
  if (grid > 8192) throw InputError("predicted image would be " + std::to_string(grid) +
                                    " px wide; pass a grid size or check the pitch and scene");
  cv::Mat img = cv::Mat::zeros(grid, grid, CV_64F);
  const double gc = grid / 2;  // object centre pixel
  const double w_sub = 1.0 / (ss * ss);
  for (int r = 0; r < albedo.rows; ++r)
    for (int c = 0; c < albedo.cols; ++c) {
      const double a = albedo.at<double>(r, c);
      if (a == 0.0) continue;
      for (int i = 0; i < ss; ++i)
        for (int j = 0; j < ss; ++j) {
          const double x = (c - cx - 0.5 + (j + 0.5) / ss) * pitch_m;
          const double y = (cy - r + 0.5 - (i + 0.5) / ss) * pitch_m;
          const Eigen::Vector2d uv = map(x, y);
          const double col = gc + uv.x(), row = gc - uv.y();  // rows grow downwards, v upwards
          const int c0 = int(std::floor(col)), r0 = int(std::floor(row));
          const double fc = col - c0, fr = row - r0;
          const double w[4] = {(1 - fr) * (1 - fc), (1 - fr) * fc, fr * (1 - fc), fr * fc};
          for (int k = 0; k < 4; ++k) {
            const int rr = r0 + (k >> 1), cc = c0 + (k & 1);
            if (rr >= 0 && rr < grid && cc >= 0 && cc < grid) img.at<double>(rr, cc) += a * w_sub * w[k];
          }
        }
    }
  out.image = img;
  return out;
}

}  // namespace iic
