#!/usr/bin/env bash
# Tests under ThreadSanitizer, built in build-tsan/ and run with TSan halting on its first report.
# Without arguments: the bounded queue and the thread pool (util_test), as scripts/test.sh runs it
# (about 30 s). Name other test targets to run those instead, e.g. the browser view's server threads
# and the synchroniser: scripts/sanitize.sh util_test net_test live_unit_test (about 5 min more).
set -euo pipefail
cd "$(dirname "$0")/.."
targets=("$@")
((${#targets[@]} == 0)) && targets=(util_test)
mkdir -p build-tsan
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSKYSTITCH_ENABLE_TESTS=ON -DSKYSTITCH_ENABLE_TSAN=ON \
  > build-tsan/configure.log
cmake --build build-tsan -j"$(nproc)" --target "${targets[@]}"
for t in "${targets[@]}"; do
  exe=$(find build-tsan/src -type f -name "$t" -perm -u+x | head -1)
  echo "sanitize: $t under ThreadSanitizer"
  TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1" "$exe" --gtest_brief=1
done
echo "sanitize: ${targets[*]}: no ThreadSanitizer report"
