#!/usr/bin/env bash
# The demo, from a fresh Debian 12 machine: install what is needed, build, simulate the default scene
# (12 UAVs hovering in a 2x6 grid at 20 m, 1280x1024 at 20 fps; 4 s of it) into demo/scene, and run
# it as a live swarm: one `skystitch uav` process per UAV streaming H.264 + KLV over UDP on loopback
# to a `skystitch ground` station, which writes demo/swarm (panorama.mp4, frames.jsonl) and serves the
# browser view whose address is printed. The swarm plays the scene at 1/40 of real time (about
# 3 minutes), so that twelve HD nodes and the station sharing two cores stitch nearly every frame
# set; the evaluation table against the simulator's truth follows.
# Extra arguments go to `skystitch simulate` (for example --seconds 2 for a quicker run).
# SKYSTITCH_DEMO_SPEED sets the playback speed (a faster machine keeps up at a higher one).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
# 4 s of the default scene, unless the arguments say how long.
seconds=(--seconds 4)
for arg in "$@"; do [[ $arg == --seconds* ]] && seconds=(); done
build/skystitch simulate --out demo/scene --force "${seconds[@]}" "$@"
echo
build/skystitch swarm demo/scene --out demo/swarm --speed "${SKYSTITCH_DEMO_SPEED:-0.025}"
echo
echo "demo: scene in $(pwd)/demo/scene, live panorama recorded in $(pwd)/demo/swarm/panorama.mp4 (per-frame data and"
echo "      live statistics: frames.jsonl; the browser view's address was printed above while the swarm ran)"
echo "      the same scene stitched offline: build/skystitch stitch demo/scene --out demo/stitched --eval"
