#!/usr/bin/env bash
# Installs the Debian 12 packages screenlit needs to build, test and run.
# Called by `make`, `make test` and `make demo`; safe to call again (does nothing
# when every package is present). Uses apt-get as root, or through sudo.
set -euo pipefail

PACKAGES=(
  cmake g++ make pkg-config ccache
  libopenimageio-dev openimageio-tools python3-openimageio
  libopenexr-dev openexr python3-imath
  libopencolorio-dev opencolorio-tools
  libeigen3-dev libjpeg-dev libfftw3-dev libcpp-httplib-dev catch2 nlohmann-json3-dev libcli11-dev
  xvfb x11-apps xdotool netpbm fonts-dejavu-core time
  chromium
  slurm-wlm munge
)
# The web capture test drives Chromium from Node (puppeteer-core, fetched by npm into the
# build tree): Debian's nodejs and npm unless a Node is already there.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  PACKAGES+=(nodejs npm)
fi
# `make fuzz` only: clang with libFuzzer and the sanitizer runtimes.
if [ "${1:-}" = "--fuzz" ]; then
  PACKAGES+=(clang libclang-rt-14-dev)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

echo "screenlit: installing Debian packages: ${missing[*]}"
if [ "$(id -u)" -eq 0 ]; then
  SUDO=""
elif command -v sudo >/dev/null 2>&1; then
  SUDO="sudo"
else
  echo "screenlit: error: missing packages (${missing[*]}) and not root; install them with apt-get" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
