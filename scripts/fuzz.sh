#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang (ASan + UBSan) into build-fuzz (or
# $VL_FUZZ_BUILD_DIR) and runs each for SECONDS (default 15) from its corpus, tests/fuzz/corpus/<t>/.
# New inputs go to build-fuzz/corpus/<t>/ (not into the repository); a crash stops with the
# crasher in build-fuzz/crashes/<t>/: copy it into tests/fuzz/corpus/<t>/ once it is fixed, where
# the normal build's fuzz_replay_<t> test replays it (tests/fuzz/README.md).
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]
# VL_FUZZ_SEED=S and VL_FUZZ_RUNS=N make a run repeatable (libFuzzer -seed, -runs; SECONDS stays
# an upper bound): CI uses them so that its result does not depend on the machine's speed or
# luck; exploratory runs leave them unset (a random seed, SECONDS of fuzzing).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${VL_FUZZ_BUILD_DIR:-$here/build-fuzz}
seconds=${1:-15}
shift || true
all=(brain_config body_config experiment_config urdf body_commands_csv brain_rates_csv
  brain_spikes_csv tf_ports mcap_reader)
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${all[@]}")

cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVL_FUZZ=ON \
  -DVL_BUILD_TESTS=OFF -DVL_BUILD_BENCHMARKS=OFF \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ >/dev/null
jobs=${VL_FUZZ_JOBS:-$(nproc)}
cmake --build "$build" -j"$jobs" --target $(printf 'fuzz_%s ' "${targets[@]}")

export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
failed=()
for t in "${targets[@]}"; do
  mkdir -p "$build/corpus/$t" "$build/crashes/$t"
  echo "== fuzz $t for $seconds s"
  # -rss_limit_mb/-malloc_limit_mb: a reader that allocates what a length field claims is a bug.
  repeat=()
  [ -n "${VL_FUZZ_SEED:-}" ] && repeat+=(-seed="$VL_FUZZ_SEED")
  [ -n "${VL_FUZZ_RUNS:-}" ] && repeat+=(-runs="$VL_FUZZ_RUNS")
  if ! "$build/bin/fuzz_$t" "${repeat[@]}" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -malloc_limit_mb=1024 -max_len=16384 -print_final_stats=1 \
      -artifact_prefix="$build/crashes/$t/" "$build/corpus/$t" "$here/tests/fuzz/corpus/$t" \
      2>"$build/fuzz_$t.log"; then
    failed+=("$t")
    tail -40 "$build/fuzz_$t.log"
  fi
  grep -E "^#[0-9]+.*DONE" "$build/fuzz_$t.log" | tail -1 || true  # inputs run, coverage
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: FAILED: ${failed[*]} (crashers in $build/crashes/)"
  exit 1
fi
echo "fuzz: ${#targets[@]} targets, $seconds s each, no crash"
