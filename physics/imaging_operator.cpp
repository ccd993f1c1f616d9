#include "physics/imaging_operator.h"

#include <cmath>

namespace iic {

namespace {

// Image-side direction cosines (Eq. 8) -> pixels (Eq. 10).
Eigen::Vector2d to_pixels(const Scene& s, double l_hat, double m_hat, double n_hat) {
  const double mp = s.pupil_magnification;
  const double den = std::sqrt(1.0 + (mp * mp - 1.0) * n_hat * n_hat);
  return {l_hat / den * s.sensor_extent.x() / s.wavelength, m_hat / den * s.sensor_extent.y() / s.wavelength};
}

double brace(const Scene& s, int i, int j, double t_i) {
  const double tn2 = s.t.squaredNorm();
  return s.R(i, j) - t_i * s.t.dot(s.R.col(j)) / tn2;
}

}  // namespace

Eigen::Vector2d map_point_exact(const Scene& s, double x, double y) {
  const Eigen::Vector3d p = s.R * Eigen::Vector3d(x, y, 0.0) + s.t;  // Eq. 4
  const Eigen::Vector3d d = p / p.norm() - s.t / s.t.norm();         // Eq. 5
  const double n_hat = std::sqrt(std::max(0.0, 1.0 - d.x() * d.x() - d.y() * d.y()));
  return to_pixels(s, d.x(), d.y(), n_hat);
}

Eigen::Vector2d map_point_first_order(const Scene& s, double x, double y) {
  return jacobian_px_per_m(s) * Eigen::Vector2d(x, y);
}

Eigen::Matrix2d jacobian_px_per_m(const Scene& s) {
  const double tn = s.t.norm();
  const Eigen::Vector2d vd = s.vd_extent();
  Eigen::Matrix2d J;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) J(i, j) = vd(i) / s.wavelength * brace(s, i, j, s.t(i)) / tn;
  return J;
}

double brace_x(const Scene& s) { return brace(s, 0, 0, s.t.x()); }
double brace_y(const Scene& s) { return brace(s, 1, 1, s.t.y()); }
double brace_y_as_printed(const Scene& s) { return brace(s, 1, 1, s.t.x()); }

Resolution resolution(const Scene& s) {
  s.validate();
  Resolution r;
  r.jacobian_px_per_m = jacobian_px_per_m(s);
  const double tn = s.t.norm();
  auto axis = [&](double b, double vd) {
    AxisResolution a;
    a.brace = b;
    // |B| <= 1; below 1e-12 the pixel step exceeds 1e12 diffraction-limited
    // resolutions: the axis is edge-on and carries no information.
    if (std::abs(b) < 1e-12) {
      a.resolvable = false;
      a.d_m = std::numeric_limits<double>::infinity();
      a.cutoff_lp_per_m = 0.0;
      return a;
    }
    a.mirrored = b < 0;
    a.d_m = s.wavelength * tn / vd / std::abs(b);
    a.cutoff_lp_per_m = 1.0 / (2.0 * a.d_m);
    return a;
  };
  r.x = axis(brace_x(s), s.vd_extent().x());
  r.y = axis(brace_y(s), s.vd_extent().y());
  return r;
}

std::vector<double> yaw_for_extent_ratio(Scene s, double ratio) {
  // With pose [yaw, 0, 0], J(1,1) does not depend on yaw (r12 = r32 = 0), so
  // the ratio of the pixels-per-metre of the two axes is monotone on each side
  // of the yaw where |J(0,0)| peaks: bracket and bisect there.
  auto f = [&](double yaw) {
    s.R = rotation_from_pose_deg(yaw, 0, 0);
    const Eigen::Matrix2d J = jacobian_px_per_m(s);
    return std::abs(J(0, 0)) / std::abs(J(1, 1)) - ratio;
  };
  std::vector<double> roots;
  const int n = 3600;
  double prev_x = -90, prev = f(prev_x);
  for (int k = 1; k <= n; ++k) {
    const double x = -90 + 180.0 * k / n, v = f(x);
    if ((prev <= 0) != (v <= 0)) {
      double a = prev_x, b = x, fa = prev;
      for (int it = 0; it < 80; ++it) {
        const double m = 0.5 * (a + b), fm = f(m);
        if ((fa <= 0) == (fm <= 0)) a = m, fa = fm;
        else b = m;
      }
      roots.push_back(0.5 * (a + b));
    }
    prev_x = x, prev = v;
  }
  return roots;
}

}  // namespace iic
