#!/usr/bin/env bash
# Configures and builds skystitch in build/ (Release, tests on). Extra arguments go to CMake's
# configure step, e.g. scripts/build.sh -DSKYSTITCH_ENABLE_ASAN=ON.
# A unity build (8 sources per compile: the heavy headers, OpenCV, Eigen, CLI11, nlohmann/json and
# GoogleTest, parsed once per batch instead of once per file) keeps a build from scratch, as CI
# makes, short; scripts/build.sh -DCMAKE_UNITY_BUILD=OFF for quicker rebuilds of one file.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DSKYSTITCH_ENABLE_TESTS=ON -DCMAKE_UNITY_BUILD=ON \
  -DCMAKE_UNITY_BUILD_BATCH_SIZE=8 "$@"
cmake --build build -j"$(nproc)"
