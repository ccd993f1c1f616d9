#!/usr/bin/env bash
# Builds a libFuzzer target with clang (ASan + libFuzzer) from the io sources
# and runs it for a fixed number of inputs. Called by CTest when clang's
# libFuzzer is present. usage: run_fuzz.sh TARGET SOURCE_DIR WORK_DIR RUNS
# Exit 77 (CTest: skipped) with the reason when clang cannot build one.
set -euo pipefail
target=$1 src=$2 work=$3 runs=$4
mkdir -p "$work/corpus_$target"
probe="$work/probe.cpp"
printf '#include <cstddef>\n#include <cstdint>\nextern "C" int LLVMFuzzerTestOneInput(const uint8_t*, size_t) { return 0; }\n' > "$probe"
if ! command -v clang++ >/dev/null; then
  echo "SKIPPED: clang++ not found (./setup.sh test installs clang and libclang-rt-14-dev)"
  exit 77
fi
if ! clang++ -fsanitize=fuzzer "$probe" -o "$work/probe" 2>"$work/probe.log"; then
  echo "SKIPPED: clang++ cannot build a libFuzzer target (install libclang-rt-14-dev):"
  cat "$work/probe.log"
  exit 77
fi
case $target in
  fuzz_config) printf 'scene:\n  t: [-0.78, 0, 0.86]\n  wavelength: 532e-9\n' > "$work/corpus_$target/seed.yaml" ;;
  fuzz_image) cp "$src/docs/sim_frame0.png" "$work/corpus_$target/seed.png" 2>/dev/null || true
              cp "$src/tests/fuzz/seed_stack.tif" "$work/corpus_$target/" ;;  # 3 pages, 16-bit
esac
clang++ -std=c++17 -O1 -g -fsanitize=fuzzer,address,undefined -I"$src" $(pkg-config --cflags opencv4 yaml-cpp libtiff-4) \
  "$src/tests/fuzz/$target.cpp" "$src/io/config.cpp" "$src/io/image_io.cpp" "$src/io/roi.cpp" "$src/io/atomic_file.cpp" \
  "$src/io/natural_sort.cpp" "$src/io/tiff_stack.cpp" "$src/io/heap_reuse.cpp" \
  -o "$work/$target" $(pkg-config --libs yaml-cpp libtiff-4) -lopencv_core -lopencv_imgcodecs -lopencv_imgproc
ASAN_OPTIONS=detect_leaks=0 "$work/$target" -runs="$runs" -max_len=4096 -seed=1 "$work/corpus_$target"
