#!/usr/bin/env bash
# Set up esb-stack on a fresh Debian/Ubuntu machine: system libraries for off-screen rendering
# (MuJoCo over EGL on Mesa, CPU only), then the Python packages and the `esb` command.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 \
    libglx-mesa0 libosmesa6 >/dev/null

python3 -m pip install --quiet --upgrade pip
python3 -m pip install --quiet -e ".[dev]"
echo "esb-stack installed: try 'esb --help', 'esb up', 'python3 -m pytest -q'"
