#!/usr/bin/env bash
# Reconstructs every shared real/simulated Metzler estimate with HIO and DIP,
# with and without conditioning, and scores each against the reconstruction
# of the cleanest estimate of the same object (DIP, conditioned): the
# registered error between the two (no ground truth exists for these data);
# and against the same method's own reconstruction of it (same conditioning).
# Two runs at a time, one thread each (more throughput than one run on two
# threads on a 2-core machine); finished runs are skipped, so it resumes.
# usage: bench/real_data_table.sh OUT_DIR [FILE_PATTERN_FILTER]
# Writes OUT_DIR/table.tsv and prints it.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: real_data_table.sh OUT_DIR [FILTER]}
FILTER=${2:-}
D=../shared/data/metzler
IIC=build/bin/iic
[ -d "$D" ] || { echo "real_data_table: $D is absent" >&2; exit 1; }
mkdir -p "$OUT"
declare -A CLEAN=(
  [5]=$D/SubsampledData/5_n50_corr_x100_nzero1.png [7]=$D/SubsampledData/7_n50_corr_x100_nzero1.png
  [F]=$D/SubsampledData/F_n50_corr_x100_nzero1.png [t]=$D/SubsampledData/t_n50_corr_x100_nzero1.png
  [L]=$D/SimData/Sim_corr_est_with_2_distinct_1_sec_images_letterL.png
  [N]=$D/SimData/Sim_corr_est_with_2_distinct_1_sec_images_letterN.png)
# Every file: the real estimates by object and number of patches, the
# simulated ones by object and exposure.
mapfile -t files < <(ls "$D"/SubsampledData/*.png | sort -V; ls "$D"/SimData/*letterL.png | sort -V; ls "$D"/SimData/*letterN.png | sort -V)
object_of() {
  local b; b=$(basename "$1" .png)
  case "$b" in Sim_*) echo "${b: -1}" ;; *) echo "${b:0:1}" ;; esac
}
jobs_file="$OUT/jobs.txt"
: > "$jobs_file"
for f in "${files[@]}"; do
  [ -n "$FILTER" ] && [[ "$f" != *$FILTER* ]] && continue
  b=$(basename "$f" .png)
  for tag in cond raw; do
    o="$OUT/${b}_$tag"
    [ -f "$o/summary.json" ] && continue
    echo "$f $o $tag" >> "$jobs_file"
  done
done
export IIC
# One job per line: FILE OUT_DIR cond|raw (-r: none when all are done).
xargs -r -P 2 -L 1 bash -c 'extra=(); [ "$2" = raw ] && extra=(--no-condition)
  "$IIC" reconstruct --autocorr "$0" --roi 0,0,127,127 --method both --threads 1 --quiet --out "$1" "${extra[@]}" \
    > "$1.log" 2>&1 || echo "failed: $0 ($1.log)"' < "$jobs_file"
echo -e "file\tmethod\tconditioning\tconsistency_with_cleanest\tdata_error\twall_s\tconsistency_with_own_cleanest" > "$OUT/table.tsv"
for f in "${files[@]}"; do
  c=$(object_of "$f")
  ref="$OUT/$(basename "${CLEAN[$c]}" .png)_cond/recon_dip.tiff"
  [ -f "$ref" ] || continue
  for tag in cond raw; do
    o="$OUT/$(basename "$f" .png)_$tag"
    [ -f "$o/summary.json" ] || continue
    for m in hio dip; do
      e=$($IIC metrics --recon "$o/recon_$m.tiff" --truth "$ref" --json | sed 's/.*"registered_error":\([^,}]*\).*/\1/')
      # The same method's own reconstruction of the cleanest estimate, with
      # the same conditioning: a reference that does not favour DIP.
      own="$OUT/$(basename "${CLEAN[$c]}" .png)_$tag/recon_$m.tiff"
      eo=$($IIC metrics --recon "$o/recon_$m.tiff" --truth "$own" --json | sed 's/.*"registered_error":\([^,}]*\).*/\1/')
      # The method's data error and wall time, read as JSON (their place in the file varies).
      read -r de ws < <(python3 -c 'import json, sys; m = json.load(open(sys.argv[1]))["methods"][sys.argv[2]]; print(m["data_error"], m["wall_seconds"])' "$o/summary.json" "$m")
      echo -e "$(basename "$f" .png)\t$m\t$tag\t$e\t$de\t$ws\t$eo" >> "$OUT/table.tsv"
    done
  done
done
column -t "$OUT/table.tsv"
