#!/usr/bin/env bash
# Capture-to-output latency and sustained frame rate of the live system on loopback, for N = 2, 4, 6
# UAVs (grids 1x2, 2x2, 2x3): each run is `skystitch swarm` on a freshly simulated scene, real time,
# and the figures are the ground station's (OUT/live_summary.json). Every node, the ground station
# and the encoders share this machine's cores, so the table says what this machine sustains.
# Usage: bench/live_latency.sh [WIDTH HEIGHT SECONDS SPEED]   (default 320 256 6 1.0)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${SKYSTITCH:-build/skystitch}
W=${1:-320}; H=${2:-256}; S=${3:-6}; SPEED=${4:-1.0}
WORK=$(mktemp -d /tmp/skystitch_live_bench.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
printf '%-4s %-5s %-10s %-8s %-8s %-10s %-10s %-12s %-8s\n' N grid size speed frames fps_out latency_ms p95_ms skipped
for grid in "1 2" "2 2" "2 3"; do
  set -- $grid
  n=$(( $1 * $2 ))
  "$BIN" simulate --quiet --rows "$1" --cols "$2" --width "$W" --height "$H" --seconds "$S" --out "$WORK/s$n" > /dev/null 2>&1
  "$BIN" swarm "$WORK/s$n" --out "$WORK/o$n" --speed "$SPEED" --http-port -1 --restream "" --no-eval --quiet \
      --base-port $(( 7000 + 10 * n )) > "$WORK/log$n" 2>&1
  python3 - "$WORK/o$n/live_summary.json" "$n" "$1x$2" "${W}x${H}" "$SPEED" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
print(f"{sys.argv[2]:<4} {sys.argv[3]:<5} {sys.argv[4]:<10} {sys.argv[5]:<8} {j['frames_out']:<8} {j['fps_out']:<10.2f} "
      f"{j['median_latency_ms']:<10.1f} {j['p95_latency_ms']:<12.1f} {j['sets_skipped']:<8}")
PY
done
