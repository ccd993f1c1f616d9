#pragma once
// The `simulate:` section of a scene file: which object, on which grid, and
// the speckle simulator's settings. Shared by `iic simulate` and `iic run`.
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "io/config.h"
#include "physics/simulator.h"

namespace iic::cli {

struct SimulationSetup {
  std::string object = "latin-F";  // glyph name, or an image path
  int size = 64;                   // glyph grid (px)
  double pitch = 0;                // > 0: object-plane pitch (m); the truth is the predicted image through the scene
  SimulatorOptions sim;
};

SimulationSetup simulation_from_config(const Config& c);
bool has_simulation(const Config& c);
// Every simulate: key written into `c` with the value used (defaults
// included), so the run's config.yaml is the resolved one.
void resolve_simulation(Config& c, const SimulationSetup& s);

// The object on the reconstruction grid: the glyph/image itself, or (pitch >
// 0) its predicted image through the scene's imaging operator, cropped to
// its support. Also reports the glint position when the object has one.
cv::Mat simulated_truth(const Config& c, const SimulationSetup& s, std::optional<cv::Point>* glint = nullptr);

}  // namespace iic::cli
