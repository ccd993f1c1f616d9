# The 28 real Metzler estimates only (objects 5, 7, F, t: 1-25 patches of 2
# frames, and 50 frames), for bench/real_consistency.sh.
items:
  - autocorr: ../../shared/data/metzler/SubsampledData/*.png
    roi: 0,0,127,127
