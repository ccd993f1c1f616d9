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

PACKAGES=(
  cmake g++ ninja-build pkg-config
  libtorch-dev libopencv-dev libfftw3-dev libeigen3-dev libcxxopts-dev
  libgtest-dev libyaml-cpp-dev nlohmann-json3-dev
  # oneDNN's headers: LibTorch already runs on this library (libdnnl2);
  # the U-Net calls it directly for its convolutions (net/onednn_conv.h).
  libdnnl-dev
  # Debian's LibTorch calls the system BLAS; without OpenBLAS that is the
  # slow reference one. Installing it switches libblas.so.3 over.
  libopenblas0-openmp
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

if [ ! -f build/CMakeCache.txt ]; then
  cmake --preset release
fi
cmake --build --preset release

case "${1:-}" in
  run)  shift; exec build/bin/iic run --config configs/default.yaml --out runs/default "$@" ;;
  test)
    shift
    ctest --preset release "$@"
    if [ "${CI:-}" = "true" ] || [ "${IIC_SANITIZE_TESTS:-0}" = "1" ]; then
      [ -f build-asan/CMakeCache.txt ] || cmake --preset debug-sanitize
      cmake --build --preset debug-sanitize
      ctest --preset debug-sanitize
    fi
    ;;
  "")   echo "setup: built build/bin/iic" ;;
  *)    echo "usage: ./setup.sh [run|test]" >&2; exit 2 ;;
esac
