#!/usr/bin/env bash
# The reconstruction quality benchmark (docs/quality.md): both methods and
# their automatic choice (--method auto), side
# by side, on simulated objects of five scripts, a point cloud, a grey
# textured disc and a letter with two glints, at six data levels (the last
# the real short-exposure estimates' regime), over seeds.
#
#   bench/quality.sh OUT_DIR [-- EXTRA_RECONSTRUCT_OPTIONS...]
#
# Environment: OBJECT_SET (fixed, pick or report; below), SEEDS (default "0 1 2"), SIZE (object pixels, default 32),
# SUBIMAGE (sub-image pixels, default 4 x SIZE; 128 with SIZE=56: an object
# that fills most of a 127-lag estimate, as the real short-exposure one does),
# JOBS (parallel one-thread runs, default 2), OBJECTS, LEVELS (subsets),
# IIC (the iic binary, default build/bin/iic: two builds side by side),
# METHOD (default auto: HIO, DIP and the choice; both: without the choice).
# EXTRA options go to every `iic reconstruct` (e.g. -- --set dip.loss=ssim),
# so two recipes compare on the same simulated data. Then
#   python3 bench/quality_report.py OUT_DIR [--montage PNG]
# prints the table (median and worst registered error per level and method).
# Reproducible bit for bit on one machine: every seed is fixed, and FFTW's
# estimate planner is used (no machine-measured plans).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${IIC:-$PWD/build/bin/iic}
O=${1:?usage: bench/quality.sh OUT_DIR [-- EXTRA_RECONSTRUCT_OPTIONS...]}
shift
[ "${1:-}" = "--" ] && shift
EXTRA=("$@")
SEEDS=${SEEDS:-0 1 2}
SIZE=${SIZE:-32}
JOBS=${JOBS:-2}
# OBJECT_SET: "fixed" (the regression set below), or objects drawn by family
# and seed (drawn-FAMILY-SEED: glyph, points, texture, bars, glints, parts):
# "pick" (seeds 1 and 2 of each family: where recipes are chosen) or
# "report" (seeds 1001 and 1002: where they are reported, never chosen on).
drawn_set() {
  local out=""
  for f in glyph points texture bars glints parts; do for s in "$@"; do out+="drawn-$f-$s "; done; done
  echo "$out"
}
case ${OBJECT_SET:-fixed} in
  fixed)  DEFAULT_OBJECTS="latin-F greek-lambda cyrillic-zhe cjk-wang hebrew-shin points-12 grey-disc F-glints" ;;
  pick)   DEFAULT_OBJECTS=$(drawn_set 1 2) ;;
  report) DEFAULT_OBJECTS=$(drawn_set 1001 1002) ;;
  *) echo "OBJECT_SET: fixed, pick or report, not '$OBJECT_SET'" >&2; exit 2 ;;
esac
OBJECTS=${OBJECTS:-$DEFAULT_OBJECTS}
LEVELS=${LEVELS:-clean r256 r32 r8 photon short}
export IIC_FFTW_PLANNER=estimate
mkdir -p "$O/runs"
S=${SUBIMAGE:-$((4 * SIZE))}  # sub-image: room for the object's lags, speckle well sampled

# level -> simulate options (realizations = frames x tiles)
level_options() {
  case $1 in
    r256)   echo "--set simulate.tiles=[4,4] --set simulate.frames=16 --set simulate.photons=200 --set simulate.read_noise=2" ;;
    r32)    echo "--set simulate.tiles=[4,4] --set simulate.frames=2 --set simulate.photons=200 --set simulate.read_noise=2" ;;
    r8)     echo "--set simulate.tiles=[4,2] --set simulate.frames=1 --set simulate.photons=200 --set simulate.read_noise=2" ;;
    photon) echo "--set simulate.tiles=[4,4] --set simulate.frames=2 --set simulate.photons=2 --set simulate.read_noise=1" ;;
    # The real short-exposure estimates' regime (docs/real-data.md): 2 frames
    # of 8 x 8 sub-images, shot noise alone, the photons of a glyph at 125 ms
    # (bench/exposure_series.sh's rate: 0.14 photons / px / s for 32 px, in
    # proportion to the object's area).
    short)  echo "--set simulate.tiles=[8,8] --set simulate.frames=2 --set simulate.read_noise=0" \
              "--set simulate.photons=$(awk "BEGIN { print 0.0175 * ($SIZE / 32) ^ 2 }")" ;;
    clean)  echo "--set simulate.tiles=[1,1] --set simulate.frames=1" ;;
    *) echo "unknown level $1" >&2; exit 2 ;;
  esac
}

# 1. Data: one simulation per object, level and seed (the seed also seeds the solvers).
jobs=()
for obj in $OBJECTS; do
  for lev in $LEVELS; do
    for s in $SEEDS; do
      case=$obj.$lev.s$s
      d=$O/data/$case
      if [ ! -f "$d/input.tiff" ]; then
        # shellcheck disable=SC2046
        $W simulate --set simulate.object="$obj" --set simulate.size="$SIZE" --set simulate.subimage=$S \
          --set simulate.bit_depth=12 --set simulate.seed=$((s + 1)) $(level_options "$lev") \
          --threads 1 --quiet --out "$d" > /dev/null
        if [ "$lev" = clean ]; then
          cp "$d/autocorr_true.tiff" "$d/input.tiff"
        else
          $W autocorr --frames "$d/frames.tiff" --subimage $S --crop $((S - 1)) --fft-plan estimate \
            --threads 1 --quiet --out "$d/fe" > /dev/null
          cp "$d/fe/autocorr.tiff" "$d/input.tiff"
        fi
        rm -f "$d/frames.tiff"
      fi
      jobs+=("$case $s")
    done
  done
done

# 2. Reconstructions, JOBS at a time, one thread each; a finished run is kept.
export QMETHOD=${METHOD:-auto} QO=$O QW=$W QEXTRA="${EXTRA[*]-}"  # options without spaces
printf '%s\n' "${jobs[@]}" | xargs -r -P "$JOBS" -L 1 bash -c '
  case=$0 seed=$1 out=$QO/runs/$0
  [ -f "$out/summary.json" ] && exit 0
  # shellcheck disable=SC2086
  "$QW" reconstruct --autocorr "$QO/data/$case/input.tiff" --truth "$QO/data/$case/truth.tiff" --method "$QMETHOD" \
    --seed "$seed" --threads 1 --quiet --out "$out" $QEXTRA > "$out.log" 2>&1 \
    || echo "failed: $case (see $out.log)" >&2'
echo "quality: $(ls "$O/runs" | wc -l) runs in $O/runs; table: python3 bench/quality_report.py $O"
