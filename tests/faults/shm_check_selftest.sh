#!/usr/bin/env bash
# The leftover check can fail: in a directory of its own, a dead Fast DDS port (its "_el" locked
# by nobody) that appears after the snapshot fails `vl_shm_check check`; one that was there
# before, or one whose "_el" a live process holds, does not.
# Usage: shm_check_selftest.sh BIN_DIR
set -uo pipefail
check=$1/vl_shm_check
d=$(mktemp -d /tmp/vl_shm_selftest.XXXXXX)
trap 'kill $holder 2>/dev/null; rm -rf "$d"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
touch "$d/fastrtps_port7400" "$d/fastrtps_port7400_el"           # dead before the snapshot
touch "$d/fastrtps_port7411" "$d/fastrtps_port7411_el"
flock "$d/fastrtps_port7411_el" sleep 60 >/dev/null 2>&1 & holder=$!  # alive: a listener holds it
"$check" snapshot "$d/snap.txt" "$d" || fail "snapshot"
"$check" check "$d/snap.txt" "$d" || fail "nothing new, but the check failed"
touch "$d/fastrtps_port7412" "$d/fastrtps_port7412_el" "$d/sem.fastrtps_port7412_mutex"
out=$("$check" check "$d/snap.txt" "$d") && fail "a new dead port passed the check: $out"
echo "$out"
echo "$out" | grep -q "fastrtps_port7412 " || fail "the new dead port is not named"
echo "$out" | grep -q "fastrtps_port7411\b" && fail "a live port was reported"
echo "$out" | grep -q "fastrtps_port7400\b" && fail "a port from before the snapshot was reported"
echo PASS
