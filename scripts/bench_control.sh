#!/usr/bin/env bash
# Benchmark of run control (docs/control.md, "Cost"): while an r-VOR run runs, N_SWAPS swaps of
# head_twist (gain 5 and back, alternating) and N_REQ control requests (`resume` of the running
# run: answered, changes nothing). Prints the loop stall per accepted swap (prepare_ms + apply_ms
# of summary.json), the loop-side reply time (request taken -> reply written, summary.json) and
# the requester-side reply time (the CLI's "reply after": first request written -> reply taken,
# its DDS participant already up): median, p99 and max.
# Usage: scripts/bench_control.sh [BUILD_DIR] [N_SWAPS] [N_REQ] [TRIALS]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
swaps=${2:-10}
reqs=${3:-50}
trials=${4:-120}
tmp=$(mktemp -d)
orch=""
cleanup() { [[ -n "$orch" ]] && kill "$orch" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
export VORLOOP_CONTROL_DOMAIN=${VORLOOP_CONTROL_DOMAIN:-$((200 + $$ % 30))}
o="$build/bin/orchestrator"
"$o" run "$here/configs/experiments/rvor.yaml" --out "$tmp/run" --trials "$trials" --no-figures \
    --quiet 2>"$tmp/log" &
orch=$!
"$o" control "$tmp/run" resume --timeout 30000 >/dev/null  # the run is up
lib="$build/lib/libvl_tf_head_twist.so"
for i in $(seq 1 "$swaps"); do
  if (( i % 2 )); then params='{correction_gain: 5.0}'; else params='{}'; fi
  "$o" swap "$tmp/run" --tf head_twist --plugin "$lib" --params "$params" --timeout 20000 \
      >>"$tmp/cli_swaps" 2>&1
done
for i in $(seq 1 "$reqs"); do
  "$o" control "$tmp/run" resume --timeout 20000 >>"$tmp/cli_reqs" 2>&1
done
"$o" control "$tmp/run" stop --timeout 20000 >/dev/null
wait "$orch" || true
orch=""
/usr/bin/python3 - "$tmp/run/summary.json" "$tmp/cli_reqs" "$tmp/cli_swaps" <<'PY'
import json, re, statistics, sys
s = json.load(open(sys.argv[1]))
def q(v, p):
    v = sorted(v); return v[min(len(v) - 1, int(round(p * (len(v) - 1))))]
def show(name, v):
    if not v: print(f"{name}: none"); return
    print(f"{name}: n={len(v)} median={statistics.median(v):.2f} p99={q(v, 0.99):.2f} "
          f"max={max(v):.2f} ms")
ok = [w for w in s.get("swaps", []) if w["result"] == "swapped"]
show("swap stall (prepare+apply)", [w["prepare_ms"] + w["apply_ms"] for w in ok])
show("  prepare", [w["prepare_ms"] for w in ok])
show("  apply", [w["apply_ms"] for w in ok])
ev = s.get("control", {}).get("events", [])
show("loop-side reply, resume", [e["reply_ms"] for e in ev if e["command"] == "resume"])
show("loop-side reply, swap (after its first step)",
     [e["reply_ms"] for e in ev if e["command"] == "swap"])
cli = lambda f: [float(x) for x in re.findall(r"reply after ([0-9.]+) ms", open(f).read())]
show("requester-side reply, resume", cli(sys.argv[2]))
show("requester-side reply, swap", cli(sys.argv[3]))
print(f"status {s['status']}, windows {s['windows']}, poll_us {json.dumps(s['control']['poll_us'])}")
PY
