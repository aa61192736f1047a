#!/usr/bin/env bash
# Installs psmesh's build and test dependencies from Debian 12 packages. Idempotent: does nothing when all are there.
set -euo pipefail
PACKAGES=(
  # toolchain
  g++ cmake ninja-build make pkg-config
  # design-card libraries
  libinsighttoolkit5-dev libgdcm-dev libeigen3-dev libopenmesh-dev libcgal-dev libtet1.5-dev libtinygltf-dev
  libdraco-dev catch2
  # chosen additions
  libcli11-dev nlohmann-json3-dev libtbb-dev libbenchmark-dev zlib1g-dev libsuitesparse-dev
  # independent readers and real clients for the export tests: meshio, gmsh, TetGen's own reader, Bullet soft
  # bodies, CalculiX, a JSON Schema validator, and Chromium for three.js (npm packages: tests/clients, below)
  python3-meshio gmsh tetgen libbullet-dev calculix-ccx python3-jsonschema chromium
  # build-tool integrations: Snakemake (workflow/), xmllint for the Slicer module description's schema check
  snakemake libxml2-utils
  # evaluation and QA: matplotlib for the plots of psmesh evaluate, plastimatch (an independent Dice), Boost.Graph
  # (the graph-cut baseline's max-flow), html5lib (a strict HTML5 parser for the QA report's test)
  python3-matplotlib plastimatch libboost-graph-dev python3-html5lib
  # robustness (issue 9): clang and its sanitizer/libFuzzer runtime for fuzz/, util-linux's unshare and mount for the
  # full-disk and read-only fault tests
  clang-14 libclang-rt-14-dev util-linux mount
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages are installed"
else
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO=sudo
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# npm clients of the glTF tests (Khronos glTF validator, three.js, playwright-core driving Debian's chromium), exact
# versions from tests/clients/package-lock.json; needs Node.js >= 18 (the machine's node, or Debian nodejs + npm).
clients="$(cd "$(dirname "$0")/.." && pwd)/tests/clients"
if [ "$clients/node_modules/.package-lock.json" -nt "$clients/package-lock.json" ]; then
  echo "install-deps: npm clients are installed"
else
  if ! command -v npm >/dev/null; then
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO=sudo
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends nodejs npm
  fi
  echo "install-deps: npm ci in tests/clients"
  npm ci --prefix "$clients" --no-audit --no-fund --loglevel=error
fi
