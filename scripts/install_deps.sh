#!/usr/bin/env bash
# Installs SmokeGS's build and run dependencies from Debian's archive only.
# Idempotent: packages already present are skipped; nothing runs apt when all are there.
set -euo pipefail

PACKAGES=(
  build-essential cmake pkg-config
  colmap
  libceres-dev libeigen3-dev
  libopencv-dev libopencv-contrib-dev
  libflann-dev libembree-dev libtbb-dev
  libgtest-dev libbenchmark-dev
  libjpeg62-turbo-dev libpng-dev libtiff-dev
  nlohmann-json3-dev
  clang libclang-rt-14-dev clang-format
  slurmctld slurmd slurm-client munge  # the slurm_end_to_end test's one-node cluster
  chromium                             # ReportBrowserTest: the HTML report in headless Chromium
  python3-numpy python3-opencv         # the README's throw-away diagnostics (/usr/bin/python3); no test uses them
)

missing=()
for pkg in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "install_deps: installing ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
