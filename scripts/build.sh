#!/usr/bin/env bash
# Configures and builds skystitch in build/ (Release, tests on). Extra arguments go to CMake's
# configure step, e.g. scripts/build.sh -DSKYSTITCH_ENABLE_ASAN=ON.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DSKYSTITCH_ENABLE_TESTS=ON "$@"
cmake --build build -j"$(nproc)"
