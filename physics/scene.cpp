#include "physics/scene.h"

#include <cmath>
#include <sstream>

#include "io/config.h"
#include "io/error.h"

namespace iic {

void Scene::validate(const std::string& where) const {
  auto bad = [&](const std::string& key, const std::string& msg) {
    throw InputError(where + "." + key + ": " + msg);
  };
  if (!(wavelength > 0) || !std::isfinite(wavelength)) bad("wavelength", "must be > 0 (metres, e.g. 532e-9)");
  if (!(pupil_magnification > 0) || !std::isfinite(pupil_magnification))
    bad("pupil_magnification", "must be > 0 (e.g. 0.116 for a 135 mm lens 1.3 m from the wall)");
  if (!(sensor_extent.minCoeff() > 0) || !sensor_extent.allFinite())
    bad("sensor_extent", "both extents must be > 0 (metres)");
  if (subimage_px.minCoeff() <= 0) bad("subimage_px", "both pixel counts must be > 0");
  if (!t.allFinite()) bad("t", "must be finite");
  // The operator's terms go up to |t|^3: past that, dx, dy and the map overflow.
  if (!std::isfinite(t.squaredNorm() * t.norm())) bad("t", "|t| is too large to compute with (|t|^3 overflows)");
  if (t.norm() == 0.0) bad("t", "the object cannot sit at the VD centre (t = 0): |t| must be > 0");
  if (!(t.z() > 0)) bad("t", "t_z must be > 0: the object must be in front of the wall (+z into the hidden scene)");
  if (!R.allFinite()) bad("R", "must be finite");
  const double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orth > 1e-6) {
    std::ostringstream m;
    m << "must be orthonormal (R^T R = I); max deviation is " << orth;
    bad("R", m.str());
  }
  if (R.determinant() < 0) bad("R", "must be a rotation (det R = +1), not a reflection");
}

Eigen::Matrix3d rotation_from_pose_deg(double yaw, double pitch, double roll) {
  const double d = M_PI / 180.0;
  const Eigen::Matrix3d Ry = Eigen::AngleAxisd(yaw * d, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Matrix3d Rx = Eigen::AngleAxisd(pitch * d, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(roll * d, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return Ry * Rx * Rz;
}

const std::vector<KeyDoc>& scene_reference() {
  const Scene d;
  auto list = [](const auto& v) { return default_text(std::vector<double>(v.data(), v.data() + v.size())); };
  const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> R = d.R;
  static const std::vector<KeyDoc> k = {
      {"wavelength", "number (m)", default_text(d.wavelength), "laser wavelength lambda"},
      {"pupil_magnification", "number", default_text(d.pupil_magnification), "m_p: the camera's magnification of the wall"},
      {"sensor_extent", "[number, number] (m)", list(d.sensor_extent), "one sub-image's extent on the sensor [L, H] (or vd_extent, not both)"},
      {"vd_extent", "[number, number] (m)", list(d.vd_extent()), "the same on the wall (the virtual detector): sensor extent / m_p"},
      {"subimage_px", "[int, int]", list(d.subimage_px.cast<double>().eval()), "sub-image size in pixels [columns, rows]"},
      {"t", "[number, number, number] (m)", list(d.t), "the hidden object's centre; the wall is z = 0, +z into the hidden scene"},
      {"R", "9 numbers (row-major)", list(R), "the object's pose: columns = its x, y and normal (a rotation; or pose_deg, not both)"},
      {"pose_deg", "[yaw, pitch, roll] (degrees)", "", "the pose as R = Ry(yaw) Rx(pitch) Rz(roll)"},
  };
  return k;
}

const std::vector<std::string>& scene_keys() {
  static const std::vector<std::string> keys = key_names(scene_reference());
  return keys;
}

Scene scene_from_config(const ConfigSection& s) {
  s.check_keys(scene_keys());
  Scene sc;
  sc.wavelength = s.get_double("wavelength", sc.wavelength);
  sc.pupil_magnification = s.get_double("pupil_magnification", sc.pupil_magnification);
  if (s.has("sensor_extent") && s.has("vd_extent"))
    throw InputError(s.where("vd_extent") + ": give either sensor_extent or vd_extent, not both");
  if (s.has("sensor_extent")) {
    const auto v = s.get_doubles("sensor_extent", 2, {});
    sc.sensor_extent = {v[0], v[1]};
  } else if (s.has("vd_extent")) {
    const auto v = s.get_doubles("vd_extent", 2, {});
    sc.sensor_extent = Eigen::Vector2d(v[0], v[1]) * sc.pupil_magnification;
  }
  if (s.has("subimage_px")) {
    const auto v = s.get_doubles("subimage_px", 2, {});
    if (v[0] != std::floor(v[0]) || v[1] != std::floor(v[1]) || v[0] < 1 || v[1] < 1)
      s.fail("subimage_px", "two positive integers [columns, rows]");
    sc.subimage_px = {int(v[0]), int(v[1])};
  }
  if (s.has("t")) {
    const auto v = s.get_doubles("t", 3, {});
    sc.t = {v[0], v[1], v[2]};
  }
  if (s.has("R") && s.has("pose_deg")) throw InputError(s.where("pose_deg") + ": give either R or pose_deg, not both");
  if (s.has("R")) {
    const auto v = s.get_doubles("R", 9, {});
    for (int i = 0; i < 9; ++i) sc.R(i / 3, i % 3) = v[i];
  } else if (s.has("pose_deg")) {
    const auto v = s.get_doubles("pose_deg", 3, {});
    sc.R = rotation_from_pose_deg(v[0], v[1], v[2]);
  }
  try {
    sc.validate(s.path().empty() ? "scene" : s.path());
  } catch (const InputError& e) {
    throw InputError(s.file() + ": " + e.what());
  }
  return sc;
}

}  // namespace iic
