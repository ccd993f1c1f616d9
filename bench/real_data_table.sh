#!/usr/bin/env bash
# Reconstructs the noisiest and the cleanest of the shared real/simulated
# Metzler estimates of each object (the rest of the folder works the same way) with HIO and DIP,
# with and without conditioning, and scores each against the reconstruction
# of the cleanest estimate of the same object (DIP, conditioned): the
# registered error between the two (no ground truth exists for these data).
# usage: bench/real_data_table.sh OUT_DIR [FILE_PATTERN_FILTER]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: real_data_table.sh OUT_DIR}
D=../shared/data/metzler
IIC=build/bin/iic
mkdir -p "$OUT"
declare -A CLEAN=(
  [5]=$D/SubsampledData/5_n50_corr_x100_nzero1.png [7]=$D/SubsampledData/7_n50_corr_x100_nzero1.png
  [F]=$D/SubsampledData/F_n50_corr_x100_nzero1.png [t]=$D/SubsampledData/t_n50_corr_x100_nzero1.png
  [L]=$D/SimData/Sim_corr_est_with_2_distinct_1_sec_images_letterL.png
  [N]=$D/SimData/Sim_corr_est_with_2_distinct_1_sec_images_letterN.png)
files=()
for c in 5 7 F t; do
  files+=("$D/SubsampledData/${c}_n2_corr_x100_nzero1_npatch1.png" "${CLEAN[$c]}")
done
for c in L N; do
  files+=("$D/SimData/Sim_corr_est_with_2_distinct_0.0625_sec_images_letter$c.png")
  files+=("${CLEAN[$c]}")
done
object_of() {
  local b; b=$(basename "$1" .png)
  case "$b" in Sim_*) echo "${b: -1}" ;; *) echo "${b:0:1}" ;; esac
}
run_one() {  # file tag extra-args...
  local f=$1 tag=$2; shift 2
  local o="$OUT/$(basename "$f" .png)_$tag"
  [ -f "$o/summary.json" ] || $IIC reconstruct --autocorr "$f" --roi 0,0,127,127 --method both --quiet --out "$o" "$@" > "$o.log" 2>&1
}
for f in "${files[@]}"; do
  [ -n "${2:-}" ] && [[ "$f" != *$2* ]] && continue
  run_one "$f" cond
  run_one "$f" raw --no-condition
done
echo -e "file\tmethod\tconditioning\tconsistency_with_cleanest\tdata_error\twall_s" > "$OUT/table.tsv"
for f in "${files[@]}"; do
  c=$(object_of "$f")
  ref="$OUT/$(basename "${CLEAN[$c]}" .png)_cond/recon_dip.tiff"
  for tag in cond raw; do
    o="$OUT/$(basename "$f" .png)_$tag"
    [ -f "$o/summary.json" ] || continue
    for m in hio dip; do
      e=$($IIC metrics --recon "$o/recon_$m.tiff" --truth "$ref" --json | sed 's/.*"registered_error":\([^,}]*\).*/\1/')
      de=$(grep -A3 "\"$m\": {" "$o/summary.json" | grep -o '"data_error": [0-9.e+-]*' | head -1 | awk '{print $2}')
      ws=$(grep -A12 "\"$m\": {" "$o/summary.json" | grep -o '"wall_seconds": [0-9.e+-]*' | head -1 | awk '{print $2}')
      echo -e "$(basename "$f" .png)\t$m\t$tag\t$e\t$de\t$ws" >> "$OUT/table.tsv"
    done
  done
done
column -t "$OUT/table.tsv"
