#pragma once
// The predicted (foreshortened) image of an albedo in the reconstruction:
// each object point is sent through the imaging operator and the albedo is
// resampled onto the reconstruction pixel grid.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "physics/scene.h"

namespace iic {

struct PredictOptions {
  bool exact = false;   // exact map (Eq. 5) instead of the first-order one (Eq. 7)
  int grid = 0;         // output grid size (pixels, square); 0 = smallest that holds the object + margin
  int supersample = 4;  // sub-points per albedo pixel and axis for the resampling
};

struct Prediction {
  cv::Mat image;          // CV_64FC1 on the reconstruction grid, object centre at (grid/2, grid/2)
  double extent_u_px = 0; // extent of the object's non-zero albedo along u (columns)
  double extent_v_px = 0; // ... along v (rows)
  std::vector<std::string> warnings;
};

// `albedo`: CV_64FC1 intensity albedo on the object plane, row 0 at the top
// (+y up), pixel pitch `pitch_m` metres, centred on the object's reference
// point. Energy (sum of albedo x sub-area) is conserved by bilinear splatting.
Prediction predict_image(const Scene& s, const cv::Mat& albedo, double pitch_m, const PredictOptions& opt = {});

}  // namespace iic
