#!/bin/sh
# Set-up for a fresh Debian bookworm machine: installs the Debian packages woc needs (skipping
# those already there), then configures and builds a Release tree in build/. POSIX sh: it runs
# where bash is not installed.
#
#   sh scripts/setup.sh            # packages + build
#   sh scripts/setup.sh --no-build # packages only
set -eu
cd "$(dirname "$0")/.."

build=1
for arg in "$@"; do
  case "$arg" in
    --no-build) build=0 ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "setup.sh: unknown option '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

# One line per need, so a reader sees why each package is here.
packages="
  build-essential cmake ninja-build pkg-config git
  libopencv-dev
  libdnnl-dev
  libeigen3-dev
  nlohmann-json3-dev
  libnanoflann-dev
  libhdf5-dev
  libsvm-dev
  libcurl4-openssl-dev
  libpugixml-dev
  libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  clang libclang-rt-14-dev
  darknet wordnet-base
  chromium chromium-driver
"
# Why: compiler and build tools; OpenCV 4.6 (core, imgproc, imgcodecs, dnn, objdetect for HOG,
# ml); oneDNN (the second feature engine); linear algebra (plane fit, linear classifier); JSON (manifests, model descriptions,
# bundles, reports); kd-tree for clustering on the floor plane; feature caches, SVM training,
# dataset fetching and ImageNet/VOC XML (toolkit only); the command line; tests and
# benchmarks; libFuzzer targets (scripts/fuzz.sh); ImageNet's synset list and WordNet 3.0
# nouns (tests: WNID look-ups); headless Chromium and its WebDriver (tests/browser: the review
# page and report.html opened in a real browser).

total=0
missing=""
for package in $packages; do
  total=$((total + 1))
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $package"
  fi
done

if [ -n "$missing" ]; then
  echo "setup.sh: installing Debian package(s):$missing"
  if [ "$(id -u)" -eq 0 ]; then
    sudo=""
  elif command -v sudo >/dev/null 2>&1; then
    sudo="sudo"
  else
    echo "setup.sh: need root or sudo to install:$missing" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  # $sudo and $missing are word lists on purpose.
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends $missing
else
  echo "setup.sh: all $total Debian packages are installed"
fi

if [ "$build" -eq 1 ]; then
  jobs=$(nproc 2>/dev/null || echo 2)
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build build -j "$jobs"
  echo
  echo "woc is built: build/apps/woc/woc"
  echo "Next: build/apps/woc/woc info      (then: sh scripts/test.sh)"
fi
