#include "cli/simulation.h"

#include "cli/run_keys.h"

#include <opencv2/imgproc.hpp>

#include "io/error.h"
#include "io/image_io.h"
#include "physics/glyphs.h"
#include "physics/predict.h"
#include "physics/scene.h"

namespace iic::cli {

bool has_simulation(const Config& c) { return c.root().has("simulate"); }

SimulationSetup simulation_from_config(const Config& c) {
  const ConfigSection s = c.section("simulate");
  s.check_keys(key_names(simulate_section().keys));
  SimulationSetup o;
  o.object = s.get_string("object", o.object);
  o.size = s.get_int32("size", o.size);
  if (o.size < 4) s.fail("size", "an integer >= 4");
  o.pitch = s.get_double("pitch", o.pitch);
  if (o.pitch < 0) s.fail("pitch", "a pitch >= 0 (metres; 0 = no imaging operator)");
  o.sim.subimage = s.get_int32("subimage", o.sim.subimage);
  const auto tiles = s.get_doubles("tiles", 2, {double(o.sim.tiles_x), double(o.sim.tiles_y)});
  o.sim.tiles_x = int(tiles[0]), o.sim.tiles_y = int(tiles[1]);
  o.sim.frames = s.get_int32("frames", o.sim.frames);
  o.sim.photons = s.get_double("photons", o.sim.photons);
  o.sim.read_noise = s.get_double("read_noise", o.sim.read_noise);
  o.sim.bit_depth = s.get_int32("bit_depth", o.sim.bit_depth);
  o.sim.seed = uint64_t(s.get_int("seed", long(o.sim.seed)));
  try {
    o.sim.validate();
  } catch (const InputError& e) {
    const std::string located = c.locate(e.what());
    throw InputError(located == e.what() ? c.name() + ": " + located : located);
  }
  return o;
}

void resolve_simulation(Config& c, const SimulationSetup& s) {
  YAML::Node n = c.node()["simulate"];
  n["object"] = s.object;
  n["size"] = s.size;
  n["pitch"] = s.pitch;
  n["subimage"] = s.sim.subimage;
  YAML::Node tiles(YAML::NodeType::Sequence);
  tiles.push_back(s.sim.tiles_x);
  tiles.push_back(s.sim.tiles_y);
  tiles.SetStyle(YAML::EmitterStyle::Flow);
  n["tiles"] = tiles;
  n["frames"] = s.sim.frames;
  n["photons"] = s.sim.photons;
  n["read_noise"] = s.sim.read_noise;
  n["bit_depth"] = s.sim.bit_depth;
  n["seed"] = s.sim.seed;
}

cv::Mat simulated_truth(const Config& c, const SimulationSetup& s, std::optional<cv::Point>* glint) {
  const bool is_glyph = s.object.find('/') == std::string::npos && s.object.find('.') == std::string::npos;
  cv::Mat obj;
  try {
    obj = is_glyph ? render_glyph(s.object, s.size) : read_image(s.object);
  } catch (const InputError& e) {  // which setting named it
    throw InputError(c.section("simulate").where("object") + ": " + e.what());
  }
  require_finite(obj, s.object);
  if (glint && s.object == "N-glint" && s.pitch == 0) *glint = glint_position(s.size);
  if (s.pitch <= 0) return obj;
  const Scene scene = scene_from_config(c.section("scene"));
  PredictOptions po;
  const Prediction p = predict_image(scene, obj, s.pitch, po);
  // Crop to the support's bounding box so the latent grid is as small as it can be.
  cv::Mat nz;
  cv::findNonZero(p.image > 1e-9 * cv::norm(p.image, cv::NORM_INF), nz);
  if (nz.empty()) throw InputError(c.name() + ": simulate: the predicted image is empty (check pitch and scene)");
  const cv::Rect box = cv::boundingRect(nz);
  return p.image(box).clone();
}

}  // namespace iic::cli
