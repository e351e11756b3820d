#!/usr/bin/env bash
# The whole test suite, from a fresh Debian 12 machine: install what is needed, build, run every test,
# then the thread-safe primitives' tests under ThreadSanitizer (scripts/sanitize.sh). Tests that need
# ../shared/data skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 600
scripts/sanitize.sh
