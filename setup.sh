#!/usr/bin/env bash
# One-step set-up for iic on Debian 12: installs what is missing (apt),
# configures and builds (build/bin/iic), then optionally runs something.
#
#   ./setup.sh          set up and build only
#   ./setup.sh run      ... then the main job on the bundled default scene
#   ./setup.sh test     ... then the whole test suite (CTest); under CI (CI=true)
#                       or with IIC_SANITIZE_TESTS=1 also the fast tests built
#                       with ASan + UBSan (preset debug-sanitize, build-asan/)
#
# Idempotent: with everything installed and built it only checks and exits fast.
set -euo pipefail
cd "$(dirname "$0")"

# What the build and the main job need (about 1.3 GB of packages, most of it
# LibTorch and OpenCV).
PACKAGES=(
  cmake g++ ninja-build pkg-config
  libtorch-dev libopencv-dev libfftw3-dev libeigen3-dev libcxxopts-dev
  libgtest-dev libyaml-cpp-dev nlohmann-json3-dev
  # libtiff's headers (the library itself comes with OpenCV): camera stacks
  # read page by page, and BigTIFF past 4 GB (io/tiff_stack.h).
  libtiff-dev
  # oneDNN's headers: LibTorch already runs on this library (libdnnl2);
  # the U-Net calls it directly for its convolutions (net/onednn_conv.h).
  libdnnl-dev
  # Debian's LibTorch calls the system BLAS; without OpenBLAS that is the
  # slow reference one. Installing it switches libblas.so.3 over.
  libopenblas0-openmp
  # The Python module (`import iic`, docs/python.md): pybind11 and the
  # headers of Debian's python3; numpy for its arrays.
  pybind11-dev python3-dev python3-numpy
)
# What only the test suite needs: clang's libFuzzer for the bounded fuzz
# runs of the image reader and the config parser (tests/fuzz), Slurm
# with munge for the end-to-end test of `iic batch` on a job array
# (tests/slurm: a private single-node cluster in a temporary folder).
# pytest for the Python module's suite (tests/python).
TEST_PACKAGES=(clang libclang-rt-14-dev slurmctld slurmd slurm-client munge python3-pytest)

mode=${1:-}
wanted=("${PACKAGES[@]}")
[ "$mode" = test ] && wanted+=("${TEST_PACKAGES[@]}")

missing=()
for p in "${wanted[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]} with apt (a few minutes on a fresh machine)"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# configure PRESET DIR: (re)configure unless DIR holds a finished configure.
# A configure that failed leaves CMakeCache.txt but no build.ninja: redo it.
configure() {
  local preset=$1 dir=$2
  if [ ! -f "$dir/build.ninja" ]; then
    echo "setup: configuring $dir (preset $preset)"
    rm -f "$dir/CMakeCache.txt"
    cmake --preset "$preset"
  fi
}

configure release build
[ -f build/bin/iic ] || echo "setup: building build/bin/iic with 2 jobs (about 15 minutes on 2 cores, LibTorch is slow to compile)"
cmake --build --preset release

case "$mode" in
  run)  shift; exec build/bin/iic run --config configs/default.yaml --out runs/default "$@" ;;
  test)
    shift
    ctest --preset release "$@"
    if [ "${CI:-}" = "true" ] || [ "${IIC_SANITIZE_TESTS:-0}" = "1" ]; then
      configure debug-sanitize build-asan
      cmake --build --preset debug-sanitize
      ctest --preset debug-sanitize
    fi
    ;;
  "")   echo "setup: built build/bin/iic" ;;
  *)    echo "usage: ./setup.sh [run|test]" >&2; exit 2 ;;
esac
