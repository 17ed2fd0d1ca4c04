#!/usr/bin/env bash
# Benchmark (not a CI test; issue 11 "Keep it true"): the r-VOR run for TRIALS trials (default 600)
# over Fast DDS shared memory, watched from outside. Reports, at the end of trial 60 and of the
# last trial but one (the run's processes exit right after the last), for every process
# (orchestrator, brain_server, body_server): RSS (VmRSS; RssAnon, the part that a leak grows;
# RssShmem, the Fast DDS segments touched so far, KiB) and open file descriptors; the run's
# /dev/shm (files, KiB); and the wall time per window of each block of 60 trials (is it flat?).
# The run gets a /dev/shm of its own (unshare --mount, a bind mount; needs root) so that the
# numbers are the run's alone. A soak with growth exits 1 (see the limits below).
# Usage: scripts/soak.sh [BUILD_DIR] [TRIALS] [OUT_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
trials=${2:-600}
out=${3:-$(mktemp -d /tmp/vl_soak.XXXXXX)}
block=60
[ "$trials" -ge $((2 * block)) ] || { echo "soak: TRIALS must be >= $((2 * block))" >&2; exit 2; }
mkdir -p "$out"
shm="$out/shm"
rm -rf "$out/run" "$shm"
mkdir -p "$shm"

unshare --mount --propagation private /bin/sh -c \
  'mount --bind "$0" /dev/shm && exec "$@"' "$shm" \
  "$build/bin/orchestrator" run "$here/configs/experiments/rvor.yaml" --trials "$trials" \
  --out "$out/run" --no-figures --quiet 2>"$out/run.log" &
orch=$!
trap 'kill "$orch" 2>/dev/null || true' EXIT

child() {  # the pid of the orchestrator's child named $1
  for t in /proc/"$orch"/task/*; do
    for c in $(cat "$t/children" 2>/dev/null); do
      [ "$(cat /proc/"$c"/comm 2>/dev/null)" = "$1" ] && { echo "$c"; return; }
    done
  done
  echo ""
}
rows() { [ -f "$out/run/cycles.csv" ] && echo $(($(wc -l <"$out/run/cycles.csv") - 1)) || echo 0; }

# One line per sample: trial, then per process rss_kib fds, then shm files, shm KiB.
sample() {
  local line="$1"
  for p in "$orch" "$(child brain_server)" "$(child body_server)"; do
    if [ -n "$p" ] && [ -r "/proc/$p/status" ]; then
      line="$line $(awk '/^(VmRSS|RssAnon|RssShmem):/ {printf "%s ", $2}' /proc/"$p"/status)"
      line="$line$(ls /proc/"$p"/fd | wc -l)"
    else
      line="$line - - - -"
    fi
  done
  echo "$line $(ls "$shm" | wc -l) $(du -sk "$shm" | cut -f1)"
}

samples="$out/samples.txt"
times="$out/block_times.txt"
: >"$samples"
start=$(date +%s.%N)
echo "0 $start" >"$times"
next_block=$block
sampled_first=0
while kill -0 "$orch" 2>/dev/null; do
  r=$(rows)
  done_trials=$((r / 100))
  if [ "$done_trials" -ge "$next_block" ]; then
    echo "$next_block $(date +%s.%N)" >>"$times"
    next_block=$((next_block + block))
  fi
  if [ "$sampled_first" -eq 0 ] && [ "$done_trials" -ge "$block" ]; then
    sample "$done_trials" >>"$samples"
    sampled_first=1
  fi
  if [ "$done_trials" -ge $((trials - 1)) ]; then
    sample "$done_trials" >>"$samples"
    break
  fi
  sleep 0.2
done
rc=0
wait "$orch" || rc=$?
trap - EXIT
end=$(date +%s.%N)
[ "$(tail -1 "$times" | cut -d' ' -f1)" -eq "$trials" ] || echo "$trials $end" >>"$times"
echo "after exit: $(ls "$shm" | wc -l) files, $(du -sk "$shm" | cut -f1) KiB in the run's /dev/shm" \
  >"$out/after.txt"

python3 - "$out" "$rc" "$trials" <<'PY'
import json, sys
out, rc, trials = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
s = json.load(open(f"{out}/run/summary.json"))
print(f"soak: {trials} trials, exit {rc}, status {s['status']}, wall {s['wall_seconds']:.1f} s")
rows = [l.split() for l in open(f"{out}/samples.txt")]
names = ["orchestrator", "brain_server", "body_server"]
# Per process: VmRSS, RssAnon (heap, stacks: what would leak), RssShmem (the Fast DDS segments it
# has touched so far: bounded by their size), fds.
print(f"{'KiB / fds':<14}" + "".join(
    f"{'RSS@' + r[0]:>10}{'anon@' + r[0]:>10}{'shmem@' + r[0]:>11}{'fds@' + r[0]:>8}" for r in rows))
for i, n in enumerate(names):
    print(f"{n:<14}" + "".join(
        f"{r[1 + 4 * i]:>10}{r[2 + 4 * i]:>10}{r[3 + 4 * i]:>11}{r[4 + 4 * i]:>8}" for r in rows))
print(f"{'/dev/shm':<14}" + "".join(f"{r[14] + ' KiB, ' + r[13] + ' files':>39}" for r in rows))
print(open(f"{out}/after.txt").read().strip())
t = [l.split() for l in open(f"{out}/block_times.txt")]
per = []
for (a, ta), (b, tb) in zip(t, t[1:]):
    ms = (float(tb) - float(ta)) * 1000 / ((int(b) - int(a)) * 100)
    per.append(ms)
    print(f"trials {int(a) + 1:>4}-{b:<4}: {ms:.3f} ms wall per window")
# Growth limits: RssAnon +10 % (and +4 MiB) from trial 60 to the end, no more fds, no more
# /dev/shm;
# the last full block's time per window within 25 % of the first's (the machine's load varies).
bad = []
if len(rows) == 2:
    a, b = rows
    for i, n in enumerate(names):
        ra, rb = a[2 + 4 * i], b[2 + 4 * i]
        if ra != "-" and rb != "-" and int(rb) > max(int(ra) * 1.10, int(ra) + 4096):
            bad.append(f"{n} RssAnon {ra} -> {rb} KiB")
        fa, fb = a[4 + 4 * i], b[4 + 4 * i]
        if fa != "-" and fb != "-" and int(fb) > int(fa):
            bad.append(f"{n} fds {fa} -> {fb}")
    if int(b[14]) > int(a[14]) or int(b[13]) > int(a[13]):
        bad.append(f"/dev/shm {a[13]} files {a[14]} KiB -> {b[13]} files {b[14]} KiB")
full = per[:-1] if len(per) > 2 else per
if len(full) >= 2 and full[-1] > full[0] * 1.25:
    bad.append(f"time per window {full[0]:.3f} -> {full[-1]:.3f} ms")
if rc != 0 or s["status"] != "completed":
    bad.append("the run did not complete")
print("soak: " + ("GROWTH/FAIL: " + "; ".join(bad) if bad else "flat"))
sys.exit(1 if bad else 0)
PY
