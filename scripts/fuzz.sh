#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) in build-fuzz/ and runs each one.
#
#   bash scripts/fuzz.sh            # 60 s per parser
#   bash scripts/fuzz.sh 600        # 10 min per parser
# Crashes are written to build-fuzz/crashes/<parser>/; the corpus grows in build-fuzz/corpus/.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ not found (sh scripts/setup.sh installs it)" >&2; exit 1; }

CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DWOC_BUILD_TESTS=ON -DWOC_BUILD_FUZZERS=ON -DWOC_BUILD_BENCHMARKS=OFF \
  "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer" \
  "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined" \
  "-DCMAKE_SHARED_LINKER_FLAGS=-fsanitize=address,undefined"
parsers=(manifest inria voc bing dataset_index model_description calibration labels
         recording_lists size_table model_bundle rejects url_map)
cmake --build build-fuzz -j "$(nproc)" --target "${parsers[@]/%/_fuzzer}"

export ASAN_OPTIONS=detect_leaks=0
# An undefined-behaviour report (e.g. an out-of-range float-to-integer conversion) is a crash too.
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
status=0
for parser in "${parsers[@]}"; do
  corpus=build-fuzz/corpus/$parser
  crashes=build-fuzz/crashes/$parser
  mkdir -p "$corpus" "$crashes"
  cp -n tests/fuzz/corpus/"$parser"/* "$corpus"/ 2>/dev/null || true
  echo "== fuzzing $parser for ${seconds}s"
  if ! build-fuzz/tests/fuzz/"$parser"_fuzzer -max_total_time="$seconds" -max_len=4096 \
      -artifact_prefix="$crashes"/ "$corpus"; then
    echo "fuzz.sh: $parser found a crash, see $crashes" >&2
    status=1
  fi
done
exit $status
