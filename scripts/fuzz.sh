#!/bin/sh
# Builds the libFuzzer targets with clang (ASan + UBSan) in build-fuzz/ and runs each one in
# turn. POSIX sh, like the other scripts.
#
#   sh scripts/fuzz.sh                  # 60 s per parser
#   sh scripts/fuzz.sh 600              # 10 min per parser
#   sh scripts/fuzz.sh 600 labels bing  # only these parsers
# Crashes are written to build-fuzz/crashes/<parser>/; the corpus grows in build-fuzz/corpus/.
# The last line of the output gives, per parser, the runs and the crashes found.
set -eu
cd "$(dirname "$0")/.."
seconds=${1:-60}
[ $# -gt 0 ] && shift
command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ not found (sh scripts/setup.sh installs it)" >&2; exit 1; }

all="manifest inria voc bing dataset_index model_description calibration labels recording_lists
     size_table model_bundle rejects url_map image_header"
parsers=${*:-$all}
# JSON inputs get room for deep nesting (issue 10); images for real headers and some pixels.
max_len_of() {
  case "$1" in
    inria|voc|recording_lists|rejects) echo 4096 ;;
    *) echo 65536 ;;
  esac
}

CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DWOC_BUILD_TESTS=ON -DWOC_BUILD_FUZZERS=ON -DWOC_BUILD_BENCHMARKS=OFF \
  "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer" \
  "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined" \
  "-DCMAKE_SHARED_LINKER_FLAGS=-fsanitize=address,undefined"
targets=""
for parser in $parsers; do targets="$targets ${parser}_fuzzer"; done
# $targets is a word list on purpose.
cmake --build build-fuzz -j "$(nproc)" --target $targets

export ASAN_OPTIONS=detect_leaks=0
# An undefined-behaviour report (e.g. an out-of-range float-to-integer conversion) is a crash too.
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
status=0
totals=""
for parser in $parsers; do
  corpus=build-fuzz/corpus/$parser
  crashes=build-fuzz/crashes/$parser
  log=build-fuzz/$parser.log
  mkdir -p "$corpus" "$crashes"
  cp tests/fuzz/corpus/"$parser"/* "$corpus"/ 2>/dev/null || true
  echo "== fuzzing $parser for ${seconds}s (inputs up to $(max_len_of "$parser") bytes)"
  if ! build-fuzz/tests/fuzz/"$parser"_fuzzer -max_total_time="$seconds" \
      -max_len="$(max_len_of "$parser")" -artifact_prefix="$crashes"/ "$corpus" 2>"$log"; then
    echo "fuzz.sh: $parser found a crash, see $crashes and $log" >&2
    status=1
  fi
  runs=$(sed -n 's/^Done \([0-9]*\) runs.*/\1/p' "$log" | tail -n 1)
  found=$(find "$crashes" -type f | wc -l)
  totals="$totals $parser=${runs:-?}runs/${found}crashes"
done
echo "fuzz.sh totals:$totals"
exit $status
