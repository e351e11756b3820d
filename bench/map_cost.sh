#!/usr/bin/env bash
# Issue 15's cost check: the mapper's time per frame at frames 1-100, 101-1000 and 1001-5000 of one
# long lawnmower survey (640 x 512 at 4 frames/s, 5 m/s, 10 strips; 5000 frames), the process within
# --max-memory (tiles and keyframes spilled beyond their shares). Prints map.json's figures, with the
# memory by phase.
# Usage: bench/map_cost.sh [WORK_DIR] [MAX_MEMORY]   (15-20 minutes on 2 cores, 3 more to simulate)
#   SIM_ARGS="--path-heading 270 --seed 2" bench/map_cost.sh DIR: another survey (its scene made once per DIR)
#   STRIPS=20 bench/map_cost.sh DIR: the same 5000 frames over 20 strips half as long (twice the strips
#   beside earlier ones: what the incremental solves leave between strips shows there)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-/tmp/skystitch_map_cost}
memory=${2:-1G}
bin=build/skystitch
[[ -x $bin ]] || { echo "map_cost: build first (scripts/build.sh)" >&2; exit 1; }
mkdir -p "$work"
if [[ ! -f $work/scene/scene.json ]]; then
  # shellcheck disable=SC2086  # SIM_ARGS is a list of options
  "$bin" simulate --out "$work/scene" --path --path-shape lawnmower --strips "${STRIPS:-10}" --seconds 1250 --speed 5 --fps 4 \
    --width 640 --height 512 --quiet ${SIM_ARGS:-}
fi
/usr/bin/time -v "$bin" map "$work/scene" --out "$work/map" --max-memory "$memory" --quiet 2>&1 |
  grep -E "keyframes of|wrote|Maximum resident"
jq '{keyframes, loops, whole_solves, relaxations, relax_s, ms_per_frame, blend_ms_per_keyframe, tiles, seam_residual_px,
  seam_residual_px_as_built, seam_residual_p95_px_as_built, rms_px,
  reprojection_px, memory_mb, final_solve}' "$work/map/map.json"
# Frames 1-100 fly the first strip alone, later ones also tie to the strip beside them: like is
# compared with like per tenth of the survey (a strip each), whose cost must not grow along it.
# Beside the time, the solves' work per frame (views x iterations, in thousands), which a busy
# machine does not change, and their iterations per keyframe.
jq -r -s 'length as $n | [to_entries[] | {tenth: (.key * 10 / $n | floor), v: .value}] | group_by(.tenth)
  | map([.[0].tenth, length, (map(.v.mapper_ms) | add / length),
         (map(.v.mapper_ms) | sort | .[length / 2 | floor]), (map(.v.solve_ms) | add / length),
         (map(.v.solve_view_iterations // 0) | add / length / 1e3),
         (map(.v.solve_iterations // 0) | add) / (map(select(.v.keyframe)) | length | if . == 0 then 1 else . end)])
  | (["tenth", "frames", "mean_ms", "median_ms", "solve_ms", "work_k", "iterations_per_keyframe"] | @tsv),
    (.[] | map(if type == "number" and . != floor then (. * 100 | round / 100) else . end) | @tsv)' \
  "$work/map/frames.jsonl"
