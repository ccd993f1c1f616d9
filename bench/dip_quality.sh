#!/usr/bin/env bash
# The DIP recipe table's check (README, "What made it work"): registered
# error of the default recipe on clean and noisy simulated 64 x 64 glyphs,
# DIP alone (its best iterate) and after the HIO polish. One thread per run,
# two runs at a time (about 2.5 min on 2 cores).
#   bench/dip_quality.sh [OUT_DIR]   (default: a temporary folder)
set -euo pipefail
cd "$(dirname "$0")/.."
W=$PWD/build/bin/iic
O=${1:-$(mktemp -d)}
mkdir -p "$O"
for g in latin-F cjk-wang greek-lambda; do
  $W simulate --set simulate.object=$g --set simulate.size=64 --set simulate.subimage=128 --set simulate.frames=1 \
    --out "$O/clean_$g" --quiet > /dev/null
done
for g in latin-F cjk-wang; do
  $W simulate --set simulate.object=$g --set simulate.size=64 --set simulate.subimage=128 --set "simulate.tiles=[5,4]" \
    --set simulate.frames=2 --set simulate.photons=50 --set simulate.bit_depth=12 --set simulate.seed=1 \
    --out "$O/noisy_$g" --quiet > /dev/null
  $W autocorr --frames "$O/noisy_$g/frames.tiff" --subimage 128 --out "$O/noisy_$g/fe" --quiet > /dev/null
done
jobs=()
for g in latin-F cjk-wang greek-lambda; do jobs+=("clean_$g 0 $O/clean_$g/autocorr_true.tiff $O/clean_$g/truth.tiff"); done
for g in latin-F cjk-wang; do
  for s in 0 1 2; do jobs+=("noisy_$g $s $O/noisy_$g/fe/autocorr.tiff $O/noisy_$g/truth.tiff"); done
done
printf '%s\n' "${jobs[@]}" | xargs -r -P 2 -L 1 bash -c \
  '"$0" reconstruct --autocorr "$3" --truth "$4" --method dip --threads 1 --seed "$2" --quiet --out "'"$O"'/run_$1_s$2" > /dev/null' "$W"
python3 - "$O" <<'PY'
import csv, glob, json, os, re, sys
for d in sorted(glob.glob(sys.argv[1] + "/run_*")):
    dip = json.load(open(d + "/summary.json"))["methods"]["dip"]
    best = int(re.search(r"at iteration (\d+)", dip["report"]).group(1))
    alone = float(list(csv.DictReader(open(d + "/trace_dip.csv")))[best]["image_error"])
    kept = dip.get("polish", {}).get("kept")
    print("%-24s DIP alone %.3f  final %.2g  polish kept %s  %.1f s" % (os.path.basename(d)[4:], alone,
          dip["registered_error"], kept, dip["wall_seconds"]))
PY
