#!/usr/bin/env bash
# All side-by-side benchmarks in one run (these machines are noisy: compare
# figures from one run only). Needs the built tree (./setup.sh) and, for the
# Python baselines, Debian's python3-numpy, python3-torch, python3-pil.
set -euo pipefail
cd "$(dirname "$0")/.."
B=build/bin/iic_bench
PY=/usr/bin/python3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "== front end (3000 x 4000 frames, S = 449)"
$B frontend --frames 10
$PY bench/frontend_numpy.py --frames 3
$PY bench/frontend_numpy.py --frames 2 --fft
echo "== HIO"
for n in 64 128; do $B hio --size $n --iters 300; $PY bench/hio_numpy.py --size $n --iters 300; done
echo "== DIP step (U-Net + autocorrelation + SSIM + Adam), 2 threads"
for n in 64 128; do
  build/bin/iic simulate --set simulate.object=latin-F --set simulate.size=$n --set simulate.subimage=$((2*n)) \
    --set simulate.frames=1 --out "$tmp/s$n" --quiet > /dev/null
  $B dip --size $n --iters 200 --threads 2
  $PY ../shared/bench/dip_reference.py "$tmp/s$n/autocorr_true.tiff" --iters 100 --threads 2
done
