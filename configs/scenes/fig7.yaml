# The paper's Fig. 7 scene: Ronchi rulings, 0.86 m behind and 0.88 m to the
# left of the VD, at camera height. The paper quotes cutoffs of 8.5 lp/mm
# (horizontal) and 11.5 lp/mm (vertical); no pose reproduces them with the
# cutoff 1 / (2 d) (README, "Imaging operator"). Pose: facing the VD centre.
scene:
  wavelength: 532.0e-9
  pupil_magnification: 0.11588
  sensor_extent: [8.3065e-4, 8.3065e-4]
  subimage_px: [449, 449]
  t: [-0.88, 0.0, 0.86]
  pose_deg: [-45.66, 0.0, 0.0]
