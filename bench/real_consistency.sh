#!/usr/bin/env bash
# Self-consistency on the real Metzler estimates, for trying a recipe: runs
# the 28 real estimates (bench/real_estimates.yaml) as one `iic batch` (two
# one-thread shards side by side; a rerun resumes) and prints, per method,
# the median registered error of the 24 two-frame estimates' reconstructions
# against the same method's reconstruction of the object's 50-frame
# estimate (lower: more self-consistent), overall and per object.
# usage: bench/real_consistency.sh OUT_DIR [--method both] [--set KEY=VALUE]...
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: bench/real_consistency.sh OUT_DIR [iic batch options]}
shift
IIC=${IIC:-build/bin/iic}
# FFTW estimate plans: HIO's figures the same on every machine (measured
# plans differ from machine to machine, and HIO lands elsewhere with them).
export IIC_FFTW_PLANNER=estimate
[ -d ../shared/data/metzler ] || { echo "real_consistency: ../shared/data/metzler is absent" >&2; exit 1; }
args=("$@")
[[ " ${args[*]-} " == *" --method "* ]] || args+=(--method both)
for shard in 0/2 1/2; do
  "$IIC" batch --manifest bench/real_estimates.yaml --out "$OUT" --shard $shard --threads 1 --quiet "${args[@]}" &
done
wait
python3 - "$OUT" "$IIC" <<'PY'
import json, os, statistics, subprocess, sys
out, iic = sys.argv[1], sys.argv[2]
for method in ("hio", "dip", "auto"):
    errors = {}
    for obj in "57Ft":
        ref = f"{out}/items/{obj}_n50_corr_x100_nzero1/recon_{method}.tiff"
        if not os.path.exists(ref):
            continue
        for patches in (1, 2, 3, 5, 10, 25):
            rec = f"{out}/items/{obj}_n2_corr_x100_nzero1_npatch{patches}/recon_{method}.tiff"
            r = subprocess.run([iic, "metrics", "--recon", rec, "--truth", ref, "--json"], capture_output=True, text=True, check=True)
            errors.setdefault(obj, []).append(json.loads(r.stdout)["registered_error"])
    if errors:
        every = [e for v in errors.values() for e in v]
        print(f"{method}: median {statistics.median(every):.3f} over {len(every)};  "
              + "  ".join(f"{o} {statistics.median(v):.2f}" for o, v in errors.items()))
PY
