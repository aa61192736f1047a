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
  # independent readers for the volume-mesh writers' tests
  python3-meshio gmsh
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages are installed"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
