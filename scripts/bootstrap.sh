#!/usr/bin/env bash
# Sets sgbot up on a fresh Debian 12 machine (as root) and runs one job. Idempotent: a second run only
# rebuilds what changed.
#
#   bash scripts/bootstrap.sh demo     set up, then run the main job: `sgbot demo` (end-to-end rearrangement)
#   bash scripts/bootstrap.sh test     set up, then run the lint checks (ruff, clang-format) and every test:
#                                      C++ (ctest) and Python (pytest)
#   bash scripts/bootstrap.sh bench    set up with PCL, then build and run the benchmarks
#   bash scripts/bootstrap.sh setup    set up only
#
# Environment: SGBOT_VENV (default .venv), CI=true turns compiler warnings into errors.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
job="${1:-demo}"
venv="${SGBOT_VENV:-.venv}"
werror=OFF
[ "${CI:-}" = "true" ] && werror=ON

log() { printf '\033[1m[sgbot] %s\033[0m\n' "$*"; }

# 1. Debian packages: the C++ toolchain and libraries the native core builds against.
apt_packages=(build-essential pkg-config libeigen3-dev libfcl-dev libqhull-dev libopencv-dev libnanoflann-dev
              libpcl-dev libgtest-dev libbenchmark-dev)  # PCL: the core's RANSAC plane fit
# the browser test of `sgbot gui` drives Debian's Chromium through its chromedriver
[ "$job" = "test" ] && apt_packages+=(chromium chromium-driver fonts-liberation)
missing=()
for package in "${apt_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "ok installed" || missing+=("$package")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "apt-get install ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" > /dev/null
fi

# 2. A virtual environment with torch 2.13.0 (CPU), the build tools and the package's dependencies.
if [ ! -x "$venv/bin/python" ]; then
  log "creating $venv"
  python3 -m venv "$venv"
fi
py="$venv/bin/python"
if ! "$py" -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '2.13.0')" 2>/dev/null; then
  log "pip install torch==2.13.0"
  "$py" -m pip install -q torch==2.13.0
fi
log "pip install build tools and dependencies"
"$py" -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.12" cmake ninja \
  numpy matplotlib pybullet pytest hypothesis

# 3. The package itself: CMake + pybind11 via scikit-build-core; build/ keeps the objects between runs.
log "pip install . (native core, SGBOT_WERROR=$werror)"
SGBOT_WERROR="$werror" "$py" -m pip install -q --no-build-isolation .

bin="$(cd "$venv/bin" && pwd)"
configure() {  # configure DIR [CMAKE OPTIONS...]: a plain CMake build of the C++ library (no Python)
  local dir="$1"
  shift
  "$bin/cmake" -S . -B "$dir" -G Ninja -DCMAKE_MAKE_PROGRAM="$bin/ninja" -DCMAKE_BUILD_TYPE=Release \
    -DSGBOT_WERROR="$werror" "$@" > /dev/null
  "$bin/cmake" --build "$dir" -j2
}

case "$job" in
  setup) log "set up; activate with: source $venv/bin/activate" ;;
  demo)
    log "sgbot demo (report folder: out/demo)"
    "$venv/bin/sgbot" demo --out out/demo
    ;;
  test)
    log "lint: ruff (check + format) and clang-format (scripts/lint.sh)"
    "$py" -m pip install -q "ruff==0.17.7" "clang-format==18.1.8"
    SGBOT_VENV="$venv" bash scripts/lint.sh
    log "pip install ray, selenium, httpx2 (Ray tests on a local instance; the GUI's browser and API tests)"
    "$py" -m pip install -q "ray>=2.9" "selenium>=4.20" "httpx2>=2.18"
    log "C++ tests (GoogleTest via ctest)"
    configure build/cpp-tests -DSGBOT_BUILD_TESTS=ON -DSGBOT_BUILD_BENCHMARKS=OFF
    "$bin/ctest" --test-dir build/cpp-tests --output-on-failure
    log "Python tests (pytest)"
    OMP_NUM_THREADS=2 "$py" -m pytest -q -p no:cacheprovider
    ;;
  bench)
    "$py" -m pip install -q small-gicp scipy python-fcl
    configure build/cpp-bench -DSGBOT_BUILD_BENCHMARKS=ON -DSGBOT_BUILD_TESTS=OFF
    build/cpp-bench/benchmarks/sgbot_bench
    "$py" benchmarks/bench_match.py --native-binary build/cpp-bench/benchmarks/sgbot_bench_cases
    ;;
  *) echo "usage: $0 demo|test|bench|setup" >&2; exit 2 ;;
esac
