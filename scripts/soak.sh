#!/usr/bin/env bash
# The live soak beyond the suite's 40 s: the swarm under 3 % dropped and 2 % damaged packets for
# SECONDS (default 600), its memory after the first half against the second's, through the suite's
# own test (Live.FivePercentLossKeepsTheGroundStationRunningInBoundedMemory). Build first.
# Usage: scripts/soak.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-600}
[[ -x build/src/skystitch/exe/live_links_test ]] || { echo "soak: build first (scripts/build.sh)" >&2; exit 1; }
SKYSTITCH_SOAK_S=$seconds build/src/skystitch/exe/live_links_test \
  --gtest_filter='Live.FivePercentLossKeepsTheGroundStationRunningInBoundedMemory'
