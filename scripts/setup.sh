#!/usr/bin/env bash
# Set-up for a fresh Debian bookworm machine: installs the Debian packages woc needs (skipping
# those already there), then configures and builds a Release tree in build/.
#
#   bash scripts/setup.sh            # packages + build
#   bash scripts/setup.sh --no-build # packages only
set -euo pipefail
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
packages=(
  build-essential cmake ninja-build pkg-config git  # compiler and build tools
  libopencv-dev        # OpenCV 4.6: core, imgproc, imgcodecs, dnn, objdetect (HOG), ml
  libeigen3-dev        # linear algebra (plane fit, linear classifier)
  nlohmann-json3-dev   # JSON for manifests, model descriptions, bundles, reports
  libnanoflann-dev     # kd-tree for clustering on the floor plane
  libhdf5-dev          # feature caches (toolkit only)
  libsvm-dev           # SVM training (toolkit only)
  libcurl4-openssl-dev # dataset fetching (toolkit only)
  libpugixml-dev       # ImageNet / PASCAL VOC XML annotations (toolkit only)
  libcli11-dev         # the woc command line
  libgtest-dev libgmock-dev libbenchmark-dev  # tests and benchmarks
  clang libclang-rt-14-dev  # libFuzzer targets (scripts/fuzz.sh)
  darknet wordnet-base  # ImageNet's synset list and WordNet 3.0 nouns (tests: WNID look-ups)
)
missing=()
for package in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$package")
  fi
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "setup.sh: installing ${#missing[@]} Debian package(s): ${missing[*]}"
  if [ "$(id -u)" -eq 0 ]; then
    sudo=()
  elif command -v sudo >/dev/null 2>&1; then
    sudo=(sudo)
  else
    echo "setup.sh: need root or sudo to install: ${missing[*]}" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo[@]}" apt-get update -qq
  "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup.sh: all ${#packages[@]} Debian packages are installed"
fi

if [ "$build" -eq 1 ]; then
  jobs=$(nproc 2>/dev/null || echo 2)
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build build -j "$jobs"
  echo
  echo "woc is built: build/apps/woc/woc"
  echo "Next: build/apps/woc/woc info      (then: bash scripts/test.sh)"
fi
