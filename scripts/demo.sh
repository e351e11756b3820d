#!/usr/bin/env bash
# The demo, from a fresh Debian 12 machine: install what is needed, build, simulate the default scene
# (12 UAVs hovering in a 2x6 grid at 20 m, 1280x1024 at 20 fps, 10 s) into demo/scene, stitch it into
# demo/stitched (panorama.mp4, frames.jsonl) and print the evaluation against the simulator's truth.
# Extra arguments go to `skystitch simulate` (for example --seconds 2 for a quicker run).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
build/skystitch simulate --out demo/scene --force "$@"
build/skystitch stitch demo/scene --out demo/stitched
echo
build/skystitch eval demo/scene demo/stitched
echo
echo "demo: scene in $(pwd)/demo/scene, panorama in $(pwd)/demo/stitched/panorama.mp4 (per-frame data: frames.jsonl)"
