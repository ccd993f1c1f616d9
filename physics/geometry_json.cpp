#include "physics/geometry_json.h"

#include "physics/imaging_operator.h"

namespace iic {

nlohmann::json rectified_json(const Rectified& r, const std::string& file) {
  return {{"file", file},
          {"pitch_m", r.pitch_m},
          {"size_px", {r.image.cols, r.image.rows}},
          {"extent_mm", {{"x", 1e3 * r.extent_x_m}, {"y", 1e3 * r.extent_y_m}}},
          {"resolution_mm", {{"dx", 1e3 * r.dx_m}, {"dy", 1e3 * r.dy_m}}},
          {"outside_fraction", r.outside_fraction},
          {"beyond_validity_points", r.beyond_validity},
          {"reference_point_px", {r.centre_px.x, r.centre_px.y}},
          {"notes", r.notes}};
}

nlohmann::json resolution_json(const Scene& s) {
  const Resolution r = resolution(s);
  nlohmann::json j;
  std::string note;
  auto axis = [&](const AxisResolution& a, const char* name) -> std::pair<nlohmann::json, nlohmann::json> {
    if (!a.resolvable) {
      note += std::string(note.empty() ? "" : "; ") + name + " axis unresolvable: the object is seen edge-on along it";
      return {nullptr, nullptr};
    }
    if (a.mirrored) note += std::string(note.empty() ? "" : "; ") + name + " axis appears mirrored (negative brace term)";
    return {a.d_m, a.cutoff_lp_per_m / 1000.0};
  };
  auto [dx, cx] = axis(r.x, "x");
  auto [dy, cy] = axis(r.y, "y");
  j["dx_m"] = dx;
  j["dy_m"] = dy;
  j["cutoff_x_lp_per_mm"] = cx;
  j["cutoff_y_lp_per_mm"] = cy;
  const auto& J = r.jacobian_px_per_m;
  j["jacobian_px_per_m"] = {{J(0, 0), J(0, 1)}, {J(1, 0), J(1, 1)}};
  j["brace_x"] = r.x.brace;
  j["brace_y"] = r.y.brace;
  if (!note.empty()) j["note"] = note;
  return j;
}

}  // namespace iic
