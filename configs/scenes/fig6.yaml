# The paper's Fig. 6 scene: an 'N' with glints on the DMD, 0.86 m behind and
# 0.78 m to the left of the VD, at camera height. 532 nm; a 135 mm lens 1.3 m
# from the wall (m_p = f / (d - f) = 0.135 / 1.165); 449-px sub-images of
# 1.85 um pixels (0.83 mm on the sensor, 7.17 mm on the wall).
# The pose is not in the text: yaw -27.9 deg reproduces the figure's 61 px
# (horizontal) vs 85 px (vertical) extents of a symmetric 'N' (README,
# "Imaging operator"); -56.5 deg is the other solution.
scene:
  wavelength: 532.0e-9
  pupil_magnification: 0.11588
  sensor_extent: [8.3065e-4, 8.3065e-4]
  subimage_px: [449, 449]
  t: [-0.78, 0.0, 0.86]
  pose_deg: [-27.9, 0.0, 0.0]
