#!/usr/bin/env bash
# Reconstructs every shared real/simulated Metzler estimate with HIO and DIP,
# with and without conditioning, as two `iic batch` runs of the manifest
# bench/real_data.yaml (two shards side by side, one thread each: more
# throughput than one run on two threads on a 2-core machine; a rerun
# resumes), and scores each reconstruction against the reconstruction of
# the cleanest estimate of the same object (DIP, conditioned) and against
# the same method's own reconstruction of it (same conditioning): no ground
# truth exists for these data.
# usage: bench/real_data_table.sh OUT_DIR
# Writes OUT_DIR/{cond,raw}/batch.{csv,md,json} (iic batch collect) and
# OUT_DIR/table.tsv, and prints the latter.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: real_data_table.sh OUT_DIR}
IIC=${IIC:-build/bin/iic}
# FFTW estimate plans: HIO's figures the same on every machine (measured
# plans differ from machine to machine, and HIO lands elsewhere with them).
export IIC_FFTW_PLANNER=estimate
[ -d ../shared/data/metzler ] || { echo "real_data_table: ../shared/data/metzler is absent" >&2; exit 1; }
for tag in cond raw; do
  extra=()
  [ $tag = raw ] && extra=(--set reconstruct.condition=false)
  for shard in 0/2 1/2; do
    "$IIC" batch --manifest bench/real_data.yaml "${extra[@]}" --out "$OUT/$tag" --shard $shard --threads 1 --quiet &
  done
  wait
  "$IIC" batch collect "$OUT/$tag" > /dev/null
done
# The cleanest estimate of each object.
declare -A CLEAN=([5]=5_n50_corr_x100_nzero1 [7]=7_n50_corr_x100_nzero1 [F]=F_n50_corr_x100_nzero1
  [t]=t_n50_corr_x100_nzero1 [L]=Sim_corr_est_with_2_distinct_1_sec_images_letterL
  [N]=Sim_corr_est_with_2_distinct_1_sec_images_letterN)
object_of() { case "$1" in Sim_*) echo "${1: -1}" ;; *) echo "${1:0:1}" ;; esac; }
registered_error() { "$IIC" metrics --recon "$1" --truth "$2" --json | sed 's/.*"registered_error":\([^,}]*\).*/\1/'; }
echo -e "file\tmethod\tconditioning\tconsistency_with_cleanest\tdata_error\twall_s\tconsistency_with_own_cleanest" > "$OUT/table.tsv"
for tag in cond raw; do
  for item in $(python3 -c 'import json, sys; print(" ".join(i["name"] for i in json.load(open(sys.argv[1]))))' "$OUT/$tag/items.json"); do
    o="$OUT/$tag/items/$item"
    [ -f "$o/summary.json" ] || continue
    c=$(object_of "$item")
    ref="$OUT/cond/items/${CLEAN[$c]}/recon_dip.tiff"
    [ -f "$ref" ] || continue
    for m in hio dip; do
      e=$(registered_error "$o/recon_$m.tiff" "$ref")
      # The same method's own reconstruction of the cleanest estimate, with
      # the same conditioning: a reference that does not favour DIP.
      eo=$(registered_error "$o/recon_$m.tiff" "$OUT/$tag/items/${CLEAN[$c]}/recon_$m.tiff")
      read -r de ws < <(python3 -c 'import json, sys; m = json.load(open(sys.argv[1]))["reconstruction"]["methods"][sys.argv[2]]; print(m["data_error"], m["wall_seconds"])' "$o/summary.json" "$m")
      echo -e "$item\t$m\t$tag\t$e\t$de\t$ws\t$eo" >> "$OUT/table.tsv"
    done
  done
done
column -t "$OUT/table.tsv"
