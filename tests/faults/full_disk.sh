#!/usr/bin/env bash
# Full file system (issue 11, defect 1): both servers' offline modes write into a 1 MiB tmpfs that
# this test mounts itself (needs root). Each must exit != 0 with a message that names the file and
# the reason.
# A failed mount fails the test: a test that silently skips would prove nothing.
# Usage: full_disk.sh BIN_DIR SOURCE_DIR
set -uo pipefail
bin=$1
src=$2
fail() { echo "FAIL: $*" >&2; exit 1; }

mnt=$(mktemp -d /tmp/vl_full_disk.XXXXXX)
logs=$(mktemp -d /tmp/vl_full_disk_logs.XXXXXX)  # outside the full file system
cleanup() { umount "$mnt" 2>/dev/null; rmdir "$mnt"; rm -rf "$logs"; }
trap cleanup EXIT
mount -t tmpfs -o size=1m tmpfs "$mnt" || fail "cannot mount a 1 MiB tmpfs on $mnt (the test needs root)"
findmnt "$mnt" >/dev/null || fail "$mnt is not a mount point after mount"

# The orchestrator on a full disk (a run over DDS) is the full_disk case of the fault matrix
# (tests/e2e/test_faults.cpp).

# 1. brain_server --offline: spikes.csv, spikes.bin and rates.csv of 5 s do not fit.
"$bin/brain_server" --offline --config "$src/configs/brain/cerebellum.yaml" --drive open-loop-vor \
  --duration-s 5 --out "$mnt/brain" >/dev/null 2>"$logs/brain.err"
rc=$?
err=$(cat "$logs/brain.err")
echo "brain: rc $rc: $(echo "$err" | tail -1)"
[ "$rc" -ne 0 ] || fail "brain_server --offline exited 0 on a full disk"
echo "$err" | grep -q "No space left on device" || fail "brain_server message does not give the reason"
rm -rf "${mnt:?}"/*

# 2. body_server --offline: joint_states.csv of 20000 windows (about 7 MB) does not fit.
printf 'window,joint,mode,value\n0,neck_yaw,velocity,1\n' >"$logs/c.csv"
"$bin/body_server" --offline --config "$src/configs/body/icub_vor_head.yaml" --commands "$logs/c.csv" \
  --windows 20000 --out "$mnt/body" >/dev/null 2>"$logs/body.err"
rc=$?
err=$(cat "$logs/body.err")
echo "body: rc $rc: $(echo "$err" | tail -1)"
[ "$rc" -ne 0 ] || fail "body_server --offline exited 0 on a full disk"
echo "$err" | grep -q "No space left on device" || fail "body_server message does not give the reason"
echo "PASS"
