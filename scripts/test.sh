#!/bin/sh
# Builds the test tree and runs every test. POSIX sh: it runs where bash is not installed.
#
#   sh scripts/test.sh              # Release tree in build/ (the one setup.sh made)
#   sh scripts/test.sh --sanitize   # AddressSanitizer + UBSan tree in build-sanitize/
#   sh scripts/test.sh -- -R cli    # extra arguments after -- go to ctest
set -eu
cd "$(dirname "$0")/.."

dir=build
sanitize=0
while [ $# -gt 0 ]; do
  case "$1" in
    --sanitize) dir=build-sanitize; sanitize=1 ;;
    --) shift; break ;;
    -h|--help) sed -n '2,6p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
  shift
done
# What is left in "$@" goes to ctest.

jobs=$(nproc 2>/dev/null || echo 2)
if [ "$sanitize" -eq 1 ]; then
  cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DWOC_BUILD_TESTS=ON \
    -DWOC_SANITIZE=ON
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
ctest --output-on-failure -j "$jobs" "$@"
