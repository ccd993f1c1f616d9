#pragma once
// The geometry of an IIC experiment (paper Sec. 2, conventions of
// shared/physics-notes.md): the virtual detector (VD) is the plane z = 0,
// x horizontal, y vertical, +z into the hidden scene; lengths in metres.
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "io/config_reference.h"

namespace iic {

class ConfigSection;

struct Scene {
  double wavelength = 532e-9;           // lambda (m)
  double pupil_magnification = 0.1159;  // m_p: 135 mm lens 1.3 m from the wall
  // Extent on the sensor of one sub-image, [L_sensor, H_sensor] (m):
  // 449 px of 1.85 um.
  Eigen::Vector2d sensor_extent{449 * 1.85e-6, 449 * 1.85e-6};
  Eigen::Vector2i subimage_px{449, 449};            // [columns, rows]
  Eigen::Vector3d t{-0.78, 0.0, 0.86};              // object centre (m)
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // pose: columns = object x, y, normal

  // The VD extent one sub-image sees: sensor extent / m_p (the paper's "VD size").
  Eigen::Vector2d vd_extent() const { return sensor_extent / pupil_magnification; }

  // Throws InputError for a non-physical scene (lambda <= 0, m_p <= 0, t = 0,
  // t_z <= 0, non-orthonormal R, ...), naming the field.
  void validate(const std::string& where = "scene") const;
};

// Pose from angles in degrees: R = Ry(yaw) * Rx(pitch) * Rz(roll), i.e. roll
// about the object's normal first, then pitch about x, then yaw about the
// vertical y axis (right-handed; positive yaw turns the object's +x axis
// towards -z, i.e. towards the wall).
Eigen::Matrix3d rotation_from_pose_deg(double yaw, double pitch, double roll);

// Reads the keys of a `scene:` section (see README): wavelength,
// pupil_magnification, sensor_extent or vd_extent, subimage_px, t, R or
// pose_deg. Unknown keys are errors. Validates the result.
Scene scene_from_config(const ConfigSection& s);

// All keys scene_from_config accepts, from scene_reference().
const std::vector<std::string>& scene_keys();
// docs/config.md's `scene:` table, with the defaults of Scene.
const std::vector<KeyDoc>& scene_reference();

}  // namespace iic
