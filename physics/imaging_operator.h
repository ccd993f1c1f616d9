#pragma once
// The imaging operator of IIC (paper Eqs. 3-12): where a point on the hidden
// object lands in the reconstruction (pixel offsets u, v from the image of
// the object's centre), and the resolution on target.
#include <limits>
#include <string>

#include <Eigen/Dense>

#include "physics/scene.h"

namespace iic {

// Exact: Eq. 5 as it stands (no Taylor step), n-hat = sqrt(1 - l^2 - m^2),
// Eq. 8 with that n-hat, Eq. 10. (x, y): metres on the object plane from its
// centre; result: (u, v) pixels, v along +y (up).
Eigen::Vector2d map_point_exact(const Scene& s, double x, double y);

// First order in object size / |t| (Eq. 7 without its quadratic term, Eq. 8
// with n-hat = 1 as in the derivation of Eqs. 11-12): the linear map
// (u, v) = J (x, y).
Eigen::Vector2d map_point_first_order(const Scene& s, double x, double y);

// J in pixels per metre: J(0,0) = (L_vd / lambda) B_xx / |t|, where
// B_ij = r_ij - t_i (t . R e_j) / |t|^2 is the brace term of Eqs. 11-12.
Eigen::Matrix2d jacobian_px_per_m(const Scene& s);

// The brace terms of Eq. 11 (x) and Eq. 12 (y), Eq. 12 in its corrected
// t_y form (physics-notes.md): B_y = r22 - t_y (t_x r12 + t_y r22 + t_z r32) / |t|^2.
double brace_x(const Scene& s);
double brace_y(const Scene& s);
// Eq. 12 exactly as printed in the paper (t_x in the second term), kept only
// to show that it coincides with the corrected form when t_y = 0.
double brace_y_as_printed(const Scene& s);

struct AxisResolution {
  bool resolvable = true;  // false: the axis is seen edge-on (brace term 0)
  bool mirrored = false;   // brace term < 0: the axis appears mirrored
  double brace = 0;        // the brace term itself
  double d_m = 0;          // resolution (m); +inf when not resolvable
  double cutoff_lp_per_m = 0;  // 1 / (2 d); 0 when not resolvable
};

struct Resolution {
  AxisResolution x, y;
  Eigen::Matrix2d jacobian_px_per_m;
};

// dx = lambda |t| / (L_sensor / m_p) / |B_x| (Eq. 11), dy likewise (Eq. 12).
Resolution resolution(const Scene& s);

// Yaw (degrees, pose_deg = [yaw, 0, 0]) for which the object's horizontal
// axis appears `ratio` times as long (in reconstruction pixels per metre,
// relative to the vertical one, after the VD's aspect) as its vertical axis.
// Returns both solutions in [-90, 90] (or none). Used to recover the pose of
// the paper's Fig. 6 from its 61 px vs 85 px extents.
std::vector<double> yaw_for_extent_ratio(Scene s, double ratio);

}  // namespace iic
