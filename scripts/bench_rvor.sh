#!/usr/bin/env bash
# Benchmark: the 60-trial r-VOR run end to end (three processes over Fast DDS, figures excluded),
# repeated; prints wall time, real-time factor and the per-window barrier overhead of each run.
# Usage: scripts/bench_rvor.sh [BUILD_DIR] [RUNS] [extra orchestrator args, e.g. --in-process]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
runs=${2:-3}
shift $(( $# > 2 ? 2 : $# )) || true
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf "%-4s %-10s %-8s %-10s %-14s %-14s\n" run wall_s rtf status barrier_med_us barrier_p99_us
for i in $(seq 1 "$runs"); do
  "$build/bin/orchestrator" run "$here/configs/experiments/rvor.yaml" --out "$tmp/run$i" \
      --no-figures --quiet "$@" 2>"$tmp/log$i" || true
  /usr/bin/python3 - "$tmp/run$i/summary.json" "$i" "$tmp/log$i" <<'PY'
import json, os, sys
if not os.path.exists(sys.argv[1]):
    print(f"{sys.argv[2]:<4} no summary.json: " + open(sys.argv[3]).read().strip().splitlines()[-1])
    sys.exit(0)
s = json.load(open(sys.argv[1]))
b = s.get("barrier_us", {})
print(f"{sys.argv[2]:<4} {s['wall_seconds']:<10.3f} {s['real_time_factor']:<8.1f} {s['status']:<10} "
      f"{b.get('median', 0):<14.1f} {b.get('p99', 0):<14.1f}")
PY
done
