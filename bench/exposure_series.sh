#!/usr/bin/env bash
# The exposure-series benchmark (docs/real-data.md, "Exposure series"): every
# real short-exposure estimate in ../shared/data/metzler/ShortExposureData
# (one character, 2 frames x 64 patches, 7.8 ms to 1.5 s) and a simulated
# series of the same shape (bench/series/sim_series.yaml; two glyphs, the
# photon count falling like the exposure: 0.14 photons per pixel per second
# and no read noise, shot-noise limited as the real estimates are, whose
# SNR it then follows from 62.5 ms to 1.25 s: docs/real-data.md),
# each reconstructed with --method auto (HIO, DIP and the choice) as one
# `iic batch` (two one-thread shards side by side; a rerun resumes). Then
# bench/exposure_report.py prints the consistency table and draws the
# labelled montage.
# Each glyph at two sizes: 32 px, and 56 px, an object that fills most of
# the 127-lag window as the real character does (53 x 15 px).
# usage: [SERIES=both|real|sim] [GLYPHS="latin-5 latin-R"] [GLYPH_SIZES="32 56"] [SHAPES=bar7] [PHOTON_RATE=0.14]
#        bench/exposure_series.sh OUT_DIR [--set KEY=VALUE]...
# (about 27 min on 2 cores for both series)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: bench/exposure_series.sh OUT_DIR [--set KEY=VALUE]...}
shift
IIC=${IIC:-build/bin/iic}
# FFTW estimate plans: the simulated series the same bit for bit on every
# machine (measured plans differ from machine to machine, and so would HIO).
export IIC_FFTW_PLANNER=estimate
mkdir -p "$OUT"
manifest=$OUT/manifest.yaml
here=$(pwd)
EXPOSURES="1500 1000 500 250 125 62.5 31.25 15.625 7.8125"
# One simulated exposure: OBJECT (a glyph name or an image file) on a SIZE
# px grid at RATE photons per pixel per second.
sim_item() {  # LABEL OBJECT SIZE RATE MS
  local photons
  photons=$(python3 -c "print(round($5 / 1000 * $4, 6))")
  echo "  - config: $here/bench/series/sim_series.yaml"
  echo "    name: sim_$1-$3px_$5ms"
  echo "    set: [simulate.object=$2, simulate.size=$3, simulate.photons=$photons]"
}
{
  echo "items:"
  if [ "${SERIES:-both}" = sim ]; then
    :
  elif [ -d ../shared/data/metzler/ShortExposureData ]; then
    echo "  - autocorr: $here/../shared/data/metzler/ShortExposureData/*.png"
    echo "    roi: 0,0,127,127"
  else
    echo "exposure_series: ../shared/data/metzler/ShortExposureData is absent: simulated series only" >&2
  fi
  [ "${SERIES:-both}" = real ] && GLYPHS="" && SHAPES=""
  for size in ${GLYPH_SIZES-32 56}; do
    # the rate is a 32 px glyph's; a larger glyph of the same albedo under
    # the same laser sends more light, in proportion to its area
    rate=$(python3 -c "print(${PHOTON_RATE:-0.14} * ($size / 32) ** 2)")
    for glyph in ${GLYPHS-latin-5 latin-R}; do
      for ms in $EXPOSURES; do sim_item "$glyph" "$glyph" "$size" "$rate" "$ms"; done
    done
  done
  # A shape like the one the real estimates hold (a thin tilted bar with a
  # blob at one end, bench/series/bar7.png: docs/real-data.md), as bright
  # as a 32 px glyph (its mass, 194, between theirs, 173 and 202), so at
  # the glyphs' rate.
  for shape in ${SHAPES-bar7}; do
    for ms in $EXPOSURES; do sim_item "$shape" "$here/bench/series/$shape.png" 64 "${PHOTON_RATE:-0.14}" "$ms"; done
  done
} > "$manifest"
for shard in 0/2 1/2; do
  "$IIC" batch --manifest "$manifest" --out "$OUT" --shard $shard --threads 1 --quiet --set 'reconstruct.methods=[auto]' "$@" &
done
wait
IIC=$IIC /usr/bin/python3 bench/exposure_report.py "$OUT"
