#!/usr/bin/env bash
# The demo, from a fresh Debian 12 machine: install what is needed, build, then simulate the default
# scene (12 UAVs hovering in a 2x6 grid at 20 m, 1280x1024 at 20 fps, 10 s) into demo/scene.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
build/skystitch simulate --out demo/scene --force "$@"
echo
echo "demo: the simulated scene is in $(pwd)/demo/scene (scene.json, uavNN.mp4, uavNN.csv, truth/)"
