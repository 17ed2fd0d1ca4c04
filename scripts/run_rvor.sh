#!/usr/bin/env bash
# The r-VOR experiment end to end on a fresh Debian 12 machine: installs the Debian packages,
# builds, runs the 60-trial closed loop (brain_server + body_server + orchestrator over Fast DDS)
# and draws the figures.
# Usage: scripts/run_rvor.sh [--seed N] [--trials N] [--out DIR] [--in-process] [--no-figures]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${VL_BUILD_DIR:-$here/build}
seed=1
extra=()
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --seed) seed=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --trials|--in-process|--no-figures)
      if [ "$1" = "--trials" ]; then extra+=("$1" "$2"); shift 2; else extra+=("$1"); shift; fi ;;
    *) echo "usage: scripts/run_rvor.sh [--seed N] [--trials N] [--out DIR] [--in-process] [--no-figures]" >&2; exit 2 ;;
  esac
done
out=${out:-$here/runs/rvor-seed$seed}

"$here/scripts/bootstrap.sh"
"$build/bin/orchestrator" run "$here/configs/experiments/rvor.yaml" --seed "$seed" --out "$out" "${extra[@]}"
echo
echo "results: $out/summary.json, $out/trials.csv (MAE, VOR gain and rates per trial)"
echo "figures: $out/figures/ (fig3a_mae.png, fig3b_velocities.png, fig3c_rasters.png, fig3d_rasters.png, fig4_topview.png)"
