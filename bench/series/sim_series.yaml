# The simulated exposure series of bench/exposure_series.sh: the simulator
# and front end at the shape of Metzler et al.'s short-exposure data (2
# frames of 8 x 8 = 64 patches of 128 px, a 127-lag estimate, a stroke
# glyph of 32 px, or of 56 px set per item), the photon count set per item
# (falling like the exposure).
# No read noise: the real estimates are shot-noise limited (their SNR grows
# like the exposure, not its square; docs/real-data.md).
simulate:
  object: latin-5
  size: 32
  subimage: 128
  tiles: [8, 8]
  frames: 2
  photons: 1500
  read_noise: 0
  bit_depth: 12
  seed: 1
frontend:
  crop: 127
reconstruct:
  methods: [auto]
  condition: true
