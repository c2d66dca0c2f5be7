#!/bin/sh
# Builds the test tree and runs every test. POSIX sh: it runs where bash is not installed.
#
#   sh scripts/test.sh              # Release tree in build/ (the one setup.sh made)
#   sh scripts/test.sh --sanitize   # AddressSanitizer + UBSan tree in build-sanitize/
#   sh scripts/test.sh --tsan       # ThreadSanitizer: the runtime's tests in build-tsan/
#   sh scripts/test.sh -- -R cli    # extra arguments after -- go to ctest
set -eu
cd "$(dirname "$0")/.."

dir=build
sanitize=0
tsan=0
while [ $# -gt 0 ]; do
  case "$1" in
    --sanitize) dir=build-sanitize; sanitize=1 ;;
    --tsan) dir=build-tsan; tsan=1 ;;
    --) shift; break ;;
    -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
# What is left in "$@" goes to ctest.

jobs=$(nproc 2>/dev/null || echo 2)
if [ "$sanitize" -eq 1 ] && [ "$tsan" -eq 1 ]; then
  echo "test.sh: --sanitize and --tsan exclude each other; run them one after the other" >&2
  exit 2
fi
if [ "$sanitize" -eq 1 ]; then
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DWOC_BUILD_TESTS=ON \
    -DWOC_SANITIZE=ON
elif [ "$tsan" -eq 1 ]; then
  # The runtime alone: threads are the truck's concern, and the toolkit's HDF5 and libsvm add
  # only uninstrumented code.
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DWOC_BUILD_TESTS=ON \
    -DWOC_BUILD_TOOLKIT=OFF -DWOC_BUILD_BENCHMARKS=OFF -DWOC_TSAN=ON
else
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DWOC_BUILD_TESTS=ON
fi
cmake --build "$dir" -j "$jobs"
if [ "$sanitize" -eq 1 ]; then
  # OpenCV's and TBB's own allocations are not ours to fix; report only errors in woc.
  export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
fi
cd "$dir"
if [ "$tsan" -eq 1 ]; then
  # Uninstrumented libraries (GNU OpenMP, TBB, oneDNN, OpenCV) are suppressed as the file says.
  export TSAN_OPTIONS="suppressions=$(pwd)/../scripts/tsan.supp:halt_on_error=1:second_deadlock_stack=1"
  # Two cases assume what the instrumented build changes, and test no thread contract: the
  # number of runtime frames above a throw, and which thread of ParallelFor takes the first index.
  export GTEST_FILTER="-ErrorTest.BacktraceListsTheFramesFromTheThrowerToTheStart:\
ParallelForTest.OtherThreadsTakeNoIndexAfterTheExceptionIsCaught"
  # The real SqueezeNet test runs some 700 forward passes on real weights, one thread each, and
  # tests no thread contract: under TSan it would take most of CI's time.
  ctest --output-on-failure -j "$jobs" -R '^runtime/' -E 'squeezenet' "$@"
  exit
fi
ctest --output-on-failure -j "$jobs" "$@"
