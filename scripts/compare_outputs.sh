#!/usr/bin/env bash
# Whether two stitch outputs are the same: frames.jsonl record for record with the timings left out
# (timings_ms, and a live run's statistics), and panorama.mp4 decoded frame by frame (an MD5 of each).
# For checking that a change to the code leaves the output alone:
#   git worktree add /tmp/before HEAD~1 && (cd /tmp/before && scripts/build.sh)
#   /tmp/before/build/skystitch stitch SCENE --out /tmp/a --quiet
#   build/skystitch stitch SCENE --out /tmp/b --quiet
#   scripts/compare_outputs.sh /tmp/a /tmp/b
# Exits 0 when both match, 1 when either differs.
set -euo pipefail
if (($# != 2)); then
  echo "usage: scripts/compare_outputs.sh OUT_DIR_A OUT_DIR_B" >&2
  exit 2
fi
for tool in jq ffmpeg; do
  command -v "$tool" > /dev/null || { echo "compare_outputs: $tool is not installed (scripts/install_deps.sh)" >&2; exit 2; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
status=0
for side in a b; do
  dir=$1
  [[ $side == b ]] && dir=$2
  jq -c 'del(.timings_ms) | del(.live)' "$dir/frames.jsonl" > "$tmp/$side.jsonl"
  ffmpeg -v error -i "$dir/panorama.mp4" -f framemd5 - | grep -v '^#' > "$tmp/$side.md5"
done
if cmp -s "$tmp/a.jsonl" "$tmp/b.jsonl"; then
  echo "frames.jsonl: identical ($(wc -l < "$tmp/a.jsonl") records, timings aside)"
else
  echo "frames.jsonl: DIFFERENT from record $(cmp "$tmp/a.jsonl" "$tmp/b.jsonl" | sed -E 's/.*line ([0-9]+).*/\1/')"
  status=1
fi
if cmp -s "$tmp/a.md5" "$tmp/b.md5"; then
  echo "panorama frames: identical ($(wc -l < "$tmp/a.md5") decoded frames)"
else
  echo "panorama frames: $(diff "$tmp/a.md5" "$tmp/b.md5" | grep -c '^<' || true) of $(wc -l < "$tmp/a.md5") differ"
  status=1
fi
exit $status
