#!/usr/bin/env bash
# Runs the test suite of an existing build (default build/), excluding benchmarks (label "bench")
# and tests of known open defects (label "open-defect": they fail until the defect is fixed;
# `ctest -L open-defect` runs them).
# Usage: scripts/test.sh [build-dir] [extra ctest args...]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
shift || true
# Stale Fast DDS shared-memory segments of crashed processes can disturb DDS tests (docs/build.md).
command -v fastdds >/dev/null 2>&1 && fastdds shm clean >/dev/null 2>&1 || true
cd "$build"
# ctest keeps only one --label-exclude, so more labels to leave out come in VL_TEST_EXCLUDE.
ctest --output-on-failure --label-exclude "bench|open-defect${VL_TEST_EXCLUDE:+|$VL_TEST_EXCLUDE}" \
  -j"$(nproc)" "$@"
