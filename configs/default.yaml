# The bundled default scene (what `./setup.sh run` runs): the paper's Fig. 6
# geometry, a glyph on the hidden object seen through the imaging operator,
# simulated speckle with shot noise, the front end, conditioning, and both
# reconstructions side by side with their errors against the known truth.
scene:
  wavelength: 532.0e-9
  pupil_magnification: 0.11588
  sensor_extent: [8.3065e-4, 8.3065e-4]
  subimage_px: [449, 449]
  t: [-0.78, 0.0, 0.86]
  pose_deg: [-27.9, 0.0, 0.0]

simulate:
  object: cjk-zhong     # a glyph name (iic run --help lists them) or an image file
  size: 64              # albedo pixels
  pitch: 80.0e-6        # albedo pixel pitch on the object (m): 5.1 mm wide
  subimage: 128         # simulated sub-image (the front end's S)
  tiles: [4, 4]
  frames: 16            # 256 speckle realizations
  photons: 200          # mean photons per pixel (shot noise)
  read_noise: 2
  bit_depth: 12
  seed: 1

reconstruct:
  methods: [hio, dip]
  condition: true
