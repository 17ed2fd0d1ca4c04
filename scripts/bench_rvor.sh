#!/usr/bin/env bash
# Benchmark: the 60-trial r-VOR run end to end (three processes over Fast DDS, recording on,
# figures excluded), repeated. Per run: the orchestrator process's wall time (what a user waits
# for), the real-time factor, the per-window barrier overhead, and where the wall time went:
#   startup   orchestrator start -> first window (servers launched, network built, discovery,
#             join probe; summary.json phases_s.startup)
#   brain     sum of the brain's compute per window (it runs in parallel with the body)
#   body      sum of the body's compute per window
#   barrier   sum over windows of (round trip - slower server's compute): transport and waits
#   tfs       sum of the transfer functions' time
#   rec       the recorder's busy time (summary.json recording_seconds)
#   shutdown  last window -> the summary written (Shutdown, final weights, files)
#   cpu_*     CPU time (user + system) of the brain, body and orchestrator processes over the whole
#             run (summary.json cpu_s): on 2 cores, what the three compete for
#   floor     futex ping-pong between two processes right before the run (bench_floor, median
#             us): the physical floor under the barrier at this moment's load
# Usage: scripts/bench_rvor.sh [BUILD_DIR] [RUNS] [extra orchestrator args, e.g. --trials 20]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
runs=${2:-3}
shift $(( $# > 2 ? 2 : $# )) || true
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf "%-3s %-7s %-6s %-9s %-8s %-8s %-6s %-7s %-6s %-6s %-7s %-6s %-6s %-5s %-9s %-8s %-8s %-8s\n" \
  run wall_s rtf status bar_med bar_p99 floor startup brain body barrier tfs rec shut cpu_brain \
  cpu_body cpu_orch load
for i in $(seq 1 "$runs"); do
  floor=0
  if [[ -x "$build/bin/bench_floor" ]]; then
    floor=$("$build/bin/bench_floor" --rounds 2000 --mechanism futex |
            /usr/bin/python3 -c 'import json,sys; print(json.load(sys.stdin)["round_trip_median_us"])')
  fi
  t0=$(date +%s.%N)
  "$build/bin/orchestrator" run "$here/configs/experiments/rvor.yaml" --out "$tmp/run$i" \
      --no-figures --quiet "$@" 2>"$tmp/log$i" || true
  t1=$(date +%s.%N)
  /usr/bin/python3 - "$tmp/run$i/summary.json" "$i" "$tmp/log$i" "$t0" "$t1" "$floor" <<'PY'
import json, os, sys
path, run, log, t0, t1, floor = sys.argv[1:7]
if not os.path.exists(path):
    print(f"{run:<3} no summary.json: " + open(log).read().strip().splitlines()[-1])
    sys.exit(0)
s = json.load(open(path))
b = s.get("barrier_us", {})
st = s.get("stage_us", {})
def total(h):  # seconds spent in a histogram's samples
    return h.get("mean_us", 0) * h.get("count", 0) / 1e6 if h else 0.0
brain = total(st.get("compute", {}).get("brain", {}))
body = total(st.get("compute", {}).get("body", {}))
tfs = total(st.get("transfer_functions", {}))
windows = s.get("windows", 0)
barrier = b.get("mean", 0) * windows / 1e6
ph = s.get("phases_s", {})
load = os.getloadavg()[0]
cpu = {k: v.get("user", 0) + v.get("sys", 0) for k, v in s.get("cpu_s", {}).items()}
print(f"{run:<3} {float(t1) - float(t0):<7.3f} {s['real_time_factor']:<6.1f} {s['status']:<9} "
      f"{b.get('median', 0):<8.1f} {b.get('p99', 0):<8.1f} {float(floor):<6.1f} "
      f"{ph.get('startup', 0):<7.3f} "
      f"{brain:<6.3f} {body:<6.3f} {barrier:<7.3f} {tfs:<6.3f} "
      f"{s.get('recording_seconds', 0):<6.3f} {ph.get('shutdown', 0):<5.3f} "
      f"{cpu.get('brain', 0):<9.3f} {cpu.get('body', 0):<8.3f} {cpu.get('orchestrator', 0):<8.3f} "
      f"{load:<8.1f}")
PY
done
