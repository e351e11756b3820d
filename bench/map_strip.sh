#!/usr/bin/env bash
# Issue 15's strip check: a simulated 500 m strip at 20 m (5 m/s for 100 s, 4 frames/s, the default
# wind and GPS errors), mapped with GPS, GPS-denied and images only, each measured against the
# truth (`skystitch eval` of the map: median/p95 error in m and GSD under each alignment, the end
# error as a share of the path, and the height rasters against the relief under the path).
# Usage: bench/map_strip.sh [WORK_DIR] [extra simulate options...]
# Over hills, with a lidar: bench/map_strip.sh /tmp/hills --terrain hills --relief-height 3 --rangefinder lidar
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-/tmp/skystitch_map_strip}
shift || true
bin=build/skystitch
[[ -x $bin ]] || { echo "map_strip: build first (scripts/build.sh)" >&2; exit 1; }
mkdir -p "$work"
if [[ ! -f $work/scene/scene.json ]]; then
  "$bin" simulate --out "$work/scene" --path --seconds 100 --speed 5 --fps 4 --quiet "$@"
fi
for positioning in gps gps-denied images; do
  echo "== positioning $positioning"
  "$bin" map "$work/scene" --out "$work/$positioning" --positioning "$positioning" --quiet 2>&1 | grep -E "keyframes of|wrote"
  "$bin" eval "$work/scene" "$work/$positioning"
done
