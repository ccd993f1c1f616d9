#pragma once
// The reconstruction mapped back to the object plane: each point (x, y) of
// a grid on the object plane is sent through the imaging operator (Eqs.
// 4-10, or its first order, Eq. 7) and the reconstruction is sampled where
// it lands. Pulling through the forward map is the inverse map, without
// inverting Eq. 5: the rectified object in metres, undistorted.
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "physics/scene.h"

namespace iic {

struct RectifyOptions {
  bool exact = true;    // the exact map (Eq. 5); false: the first order (the Jacobian, Eq. 7)
  double pitch_m = 0;   // metres per rectified pixel; 0: the finest the reconstruction supports
  // Fraction of the rectified image's peak above which a pixel counts to
  // the object's extent: a binary object's edge, blurred by the resampling,
  // passes half its value at the true edge.
  double extent_level = 0.5;
  // The object's reference point in the reconstruction (column, row); unset
  // (negative): its intensity centroid, rounded to a pixel. A reconstruction
  // registered onto a prediction has it where predict_image puts it.
  cv::Point2d reference_px{-1, -1};
  // Where given (and reference_px is not): a glint, a point reflector, at
  // this object-plane position (x, y in metres from the reference point).
  // The reconstruction's brightest pixel is taken as its image, and the
  // reference point is put where the glint's position maps back from it:
  // the shift ambiguity fixed by the object itself, not by the centroid.
  std::optional<cv::Point2d> glint_m;
  // The reference point on a pixel corner of the rectified grid (an even
  // grid) instead of a pixel centre: predict_image's convention for an
  // albedo of even size (rectify.cpp).
  bool corner_reference = false;
  void validate() const;  // throws InputError naming the field
};

struct Rectified {
  cv::Mat image;            // CV_64FC1 on the object plane: row 0 at the top (+y up), x to the right
  double pitch_m = 0;       // metres per pixel of `image`
  cv::Point2d centre_px;    // the object's reference point in the reconstruction (column, row)
  double extent_x_m = 0, extent_y_m = 0;  // the object's extent above extent_level x peak
  double dx_m = 0, dy_m = 0;              // the resolution there (Eqs. 11-12): the extents' uncertainty
  double outside_fraction = 0;  // of the grid's points, those landing outside the reconstruction (set to 0)
  long beyond_validity = 0;     // exact map: points where n-hat^2 < 0 (no real image direction; set to 0)
  std::vector<std::string> notes;
};

// `recon`: CV_64FC1 reconstruction (row 0 at the top, v up). Its intensity
// centroid is taken as the object's reference point: a reconstruction is
// known only up to a shift (and the 180-degree twin; rectify each).
// Throws InputError for an axis seen edge-on or a bad option.
Rectified rectify(const Scene& s, const cv::Mat& recon, const RectifyOptions& opt = {});

}  // namespace iic
