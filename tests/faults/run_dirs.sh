#!/usr/bin/env bash
# Run directories (issue 11, defect 2): a run locks its directory, refuses a non-empty one without
# --force, --force removes what an earlier run wrote (and nothing else), --out "" is refused, and
# two runs without --out and with the same seed get two directories.
# Usage: run_dirs.sh BIN_DIR SOURCE_DIR
set -uo pipefail
bin=$1
src=$2
cfg=$src/configs/experiments/rvor.yaml
fail() { echo "FAIL: $*" >&2; exit 1; }
work=$(mktemp -d /tmp/vl_run_dirs.XXXXXX)
pids=()
cleanup() { for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null; done; rm -rf "$work"; }
trap cleanup EXIT
run() { "$bin/orchestrator" run "$cfg" --in-process --no-figures --quiet "$@"; }

# --out "" is an error, not the default directory.
run --trials 1 --out "" 2>"$work/e.log"; rc=$?
[ "$rc" -eq 2 ] || fail "--out '' exited $rc"
grep -q "non-empty" "$work/e.log" || fail "--out '' message: $(cat "$work/e.log")"

# Two runs into one --out: the second is refused while the first holds the lock.
# 30 trials: a few seconds on a quiet machine (3 trials ended before the second run started).
run --trials 30 --out "$work/a" 2>"$work/a1.log" &
pids+=($!)
for _ in $(seq 300); do [ -e "$work/a/.lock" ] && break; sleep 0.02; done
run --trials 1 --out "$work/a" 2>"$work/a2.log"; rc=$?
kill -0 "${pids[0]}" 2>/dev/null || fail "the first run ended before the second was refused: no proof"
[ "$rc" -eq 2 ] || fail "second run into a locked directory exited $rc"
grep -q "another run is writing into this directory" "$work/a2.log" || fail "lock message: $(cat "$work/a2.log")"
wait "${pids[0]}" || fail "the first run failed: $(cat "$work/a1.log")"
grep -q '"status": "completed"' "$work/a/summary.json" || fail "first run not completed"

# A finished run's directory: refused without --force; --force clears the run's files only.
mkdir -p "$work/a/figures"; echo old >"$work/a/figures/old.png"; echo old >"$work/a/plot.log"
echo mine >"$work/a/notes.txt"
run --trials 1 --out "$work/a" 2>"$work/a3.log"; rc=$?
[ "$rc" -eq 2 ] || fail "non-empty directory without --force exited $rc"
grep -q "not empty" "$work/a3.log" || fail "non-empty message: $(cat "$work/a3.log")"
run --trials 1 --out "$work/a" --force 2>"$work/a4.log" || fail "--force run failed: $(cat "$work/a4.log")"
[ -e "$work/a/figures" ] && fail "--force left figures/ of the earlier run"
[ -e "$work/a/plot.log" ] && fail "--force left plot.log of the earlier run"
[ -e "$work/a/notes.txt" ] || fail "--force removed a file that no run writes"
python3 -c "import json,sys; s=json.load(open(sys.argv[1])); assert s['trials']==1, s['trials']" \
  "$work/a/summary.json" || fail "summary of the --force run"

# Two concurrent runs without --out, same seed: two directories, both complete.
mkdir "$work/cwd"
( cd "$work/cwd" && run --trials 2 2>"$work/d1.log" ) &
p1=$!
( cd "$work/cwd" && run --trials 2 2>"$work/d2.log" ) &
p2=$!
pids+=($p1 $p2)
wait $p1 || fail "default run 1: $(cat "$work/d1.log")"
wait $p2 || fail "default run 2: $(cat "$work/d2.log")"
for d in rvor-seed1 rvor-seed1-2; do
  grep -q '"status": "completed"' "$work/cwd/runs/$d/summary.json" || fail "runs/$d incomplete"
done
echo PASS
