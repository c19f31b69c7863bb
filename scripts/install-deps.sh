#!/usr/bin/env bash
# Installs what skybrick needs to build, test and benchmark on Debian 12, as root (or via sudo).
# Idempotent: packages already present are not downloaded again.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libopenvdb-dev libboost-iostreams-dev libtbb-dev
  libcfitsio-dev wcslib-dev libzfp-dev
  libcpp-httplib-dev libopenimageio-dev
  nlohmann-json3-dev libcli11-dev zlib1g-dev
  # CASA/MIRIAD images (casacore, with the measures tables it looks up for an image's telescope).
  casacore-dev casacore-data-observatories casacore-data-tai-utc
  # IDIA-schema HDF5 images (CARTA's fits2idia).
  libhdf5-dev
  libgtest-dev
  # Used by tests and benchmarks: reading .npy / FITS back, timing with peak RSS.
  python3-numpy python3-astropy python3-fitsio time
  # The radio-format tests make their CASA image and HDF5 inputs at test time.
  python3-casacore python3-h5py
  # FITS cutouts are checked with HEASARC's fitsverify; wrk drives the HTTP benchmarks.
  fitsverify wrk
  # The viewer's tests: Debian's chromium (headless, WebGL2 through SwiftShader).
  chromium
  # bench/render/render_compare.sh: VTK's CPU ray caster in the same run, off screen;
  # bench/render/render_cost.sh fits the render cost model with scipy's non-negative least squares.
  python3-vtk9 xvfb python3-scipy
  # The fuzz smoke run (tests/fuzz/run.sh): clang with libFuzzer and the sanitizers' runtime.
  clang libclang-rt-14-dev
  # Parallel ingest (mpirun -np N skybrick ingest) and the fleet of replicas behind a balancer.
  openmpi-bin libopenmpi-dev haproxy curl
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

# Node and npm drive chromium (playwright-core from npm). Any node >= 18 will do: only when there is
# none are Debian's packages installed (a node from elsewhere, e.g. NodeSource, conflicts with them).
command -v node >/dev/null && command -v npm >/dev/null || missing+=(nodejs npm)

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: everything is installed"
  exit 0
fi

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done"
