#!/usr/bin/env bash
# Progress inside a long trial (issue 11, defect 10): with windows_per_trial 1000000 the run must
# still print a progress line within a few seconds of wall time. The run is stopped after 12 s.
# Usage: progress.sh BIN_DIR SOURCE_DIR
set -uo pipefail
bin=$1
src=$2
fail() { echo "FAIL: $*" >&2; exit 1; }
work=$(mktemp -d /tmp/vl_progress.XXXXXX)
pid=""
cleanup() { [ -n "$pid" ] && kill -9 "$pid" 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT
cp -r "$src/configs" "$work/configs"
sed -i -e 's/^\(  windows_per_trial:\) *[0-9]*/\1 1000000/' -e 's/^\(  trials:\) *[0-9]*/\1 1/' \
  "$work/configs/experiments/rvor.yaml"
grep -q "windows_per_trial: 1000000" "$work/configs/experiments/rvor.yaml" || fail "config edit failed"
# --no-control: the run is killed with -9 below, and a killed run's control participant would
# leave its shared-memory files in /dev/shm; with every participant in-process and no control
# topic the run has no DDS participant at all.
"$bin/orchestrator" run "$work/configs/experiments/rvor.yaml" --in-process --no-figures \
  --no-control --out "$work/run" 2>"$work/err.log" &
pid=$!
sleep 12
kill -0 "$pid" 2>/dev/null || { cat "$work/err.log"; fail "the run ended early"; }
kill -9 "$pid"; wait "$pid" 2>/dev/null; pid=""
cat "$work/err.log"
grep -Eq "window [0-9]+/1000000 of the trial" "$work/err.log" || fail "no progress line in 12 s"
echo PASS
