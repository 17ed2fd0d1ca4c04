#!/usr/bin/python3
"""End-to-end test of tools/plot_run.py on synthetic run directories (ctest: plot_run_synthetic).

Writes runs with make_synthetic_run.py (same directory) into a temporary directory, runs the tool
as a separate process with this interpreter, and checks: every figure is a valid, non-blank PNG;
an aborted run with fewer trials is plotted and reported; a missing file, a truncated or corrupt
spikes.bin and a malformed CSV value give exit status 2 and a message naming the file and the
position.
"""

import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

import numpy as np
import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
TOOL = os.path.join(REPO, "tools", "plot_run.py")
GENERATOR = os.path.join(HERE, "make_synthetic_run.py")
FIGURES = ["fig3a_mae.png", "fig3b_velocities.png", "fig3c_rasters.png", "fig3d_rasters.png",
           "fig4_topview.png", "rates_per_trial.png", "weights.png"]

failures = []
passed = 0


def check(condition, what):
    global passed
    if condition:
        passed += 1
    else:
        failures.append(what)
        print(f"FAIL: {what}")


def run(args):
    result = subprocess.run([sys.executable] + args, capture_output=True, text=True, timeout=90)
    return result.returncode, result.stdout, result.stderr


def make(run_dir, *options):
    code, out, err = run([GENERATOR, run_dir] + list(options))
    if code != 0:
        sys.exit(f"generator failed ({code}): {out}{err}")


def check_png(path):
    """Valid PNG (signature, IHDR CRC, decodable) that is not blank and not tiny."""
    name = os.path.basename(path)
    if not os.path.isfile(path):
        check(False, f"{name} exists")
        return
    with open(path, "rb") as f:
        blob = f.read()
    check(blob[:8] == b"\x89PNG\r\n\x1a\n", f"{name}: PNG signature")
    length, chunk = struct.unpack(">I4s", blob[8:16])
    check(chunk == b"IHDR" and length == 13, f"{name}: IHDR first")
    width, height = struct.unpack(">II", blob[16:24])
    crc = struct.unpack(">I", blob[16 + length:20 + length])[0]
    check(zlib.crc32(blob[12:16 + length]) == crc, f"{name}: IHDR CRC")
    check(width >= 800 and height >= 400, f"{name}: size {width}x{height} >= 800x400")
    check(len(blob) > 20000, f"{name}: {len(blob)} bytes > 20 kB")
    pixels = mpimg.imread(path)[..., :3]
    check(pixels.shape[:2] == (height, width), f"{name}: decodes to {width}x{height}")
    ink = np.mean(np.any(pixels < 0.9, axis=-1))
    check(0.02 < ink < 0.9, f"{name}: fraction of drawn pixels {ink:.3f} in (0.02, 0.9)")
    colored = np.mean(np.ptp(pixels, axis=-1) > 0.2)
    check(colored > 0.001, f"{name}: has coloured data ({colored:.4f} of pixels)")


def expect_error(run_dir, needles, what):
    code, out, err = run([TOOL, run_dir, "--out", os.path.join(run_dir, "figs")])
    check(code == 2, f"{what}: exit status {code}, expected 2")
    for needle in needles:
        check(needle in err, f"{what}: stderr {err.strip()!r} mentions {needle!r}")
    check("Traceback" not in err, f"{what}: no Python traceback")


def main():
    tmp = tempfile.mkdtemp(prefix="plot_run_test_")
    try:
        # 1. A complete 5-trial run with weight statistics: all figures, in RUN_DIR/figures.
        full = os.path.join(tmp, "full")
        make(full, "--trials", "5", "--seed", "3")
        code, out, err = run([TOOL, full])
        check(code == 0, f"full run: exit status {code} ({err.strip()})")
        check("completed, 5 trials" in out, f"full run: summary line in {out!r}")
        for fig in FIGURES:
            path = os.path.join(full, "figures", fig)
            check_png(path)
            check(f"wrote {path}" in out, f"full run: prints path of {fig}")

        # 2. An aborted run: 3 complete trials + 40 windows, no weight columns, --out elsewhere.
        aborted = os.path.join(tmp, "aborted")
        out_dir = os.path.join(tmp, "aborted_figures")
        make(aborted, "--trials", "60", "--windows", "340", "--aborted", "--no-weights")
        code, out, err = run([TOOL, aborted, "--out", out_dir])
        check(code == 0, f"aborted run: exit status {code} ({err.strip()})")
        check("aborted, 3 trials" in out, f"aborted run: summary line in {out!r}")
        check("run aborted at window 340" in out, "aborted run: reports the aborted window")
        check("trial 4 is partial (40 of 100 windows in cycles.csv)" in out,
              "aborted run: partial trial noted")
        check("weights.png skipped" in out, "aborted run: notes the missing weight columns")
        check(not os.path.exists(os.path.join(out_dir, "weights.png")), "aborted: no weights.png")
        check(not os.path.exists(os.path.join(aborted, "figures")), "aborted: nothing in RUN_DIR")
        for fig in FIGURES[:-1]:
            check_png(os.path.join(out_dir, fig))

        # 2b. Aborted inside the first trial: no complete trial, the traces are still drawn.
        early = os.path.join(tmp, "early")
        make(early, "--trials", "60", "--windows", "40", "--aborted")
        code, out, err = run([TOOL, early])
        check(code == 0, f"early abort: exit status {code} ({err.strip()})")
        check("aborted, 0 complete trials, 40 windows" in out, f"early abort: summary in {out!r}")
        check("no complete trial: fig3a_mae.png" in out, "early abort: notes skipped figures")
        check(not os.path.exists(os.path.join(early, "figures", "fig3a_mae.png")),
              "early abort: no fig3a_mae.png")
        check_png(os.path.join(early, "figures", "fig3b_velocities.png"))

        # 3. Missing required file.
        missing = os.path.join(tmp, "missing")
        shutil.copytree(full, missing)
        os.remove(os.path.join(missing, "cycles.csv"))
        expect_error(missing, ["cycles.csv", "not found"], "missing cycles.csv")

        # 4. Truncated spikes.bin: 5 bytes of a 12-byte record cut off.
        truncated = os.path.join(tmp, "cut")
        shutil.copytree(full, truncated)
        spikes = os.path.join(truncated, "spikes.bin")
        with open(spikes, "rb") as f:
            blob = f.read()
        with open(spikes, "wb") as f:
            f.write(blob[:-5])
        expect_error(truncated, ["spikes.bin", "truncated", "not a multiple of 12", "incomplete"],
                     "truncated spikes.bin")
        with open(spikes, "wb") as f:
            f.write(blob[:30])
        expect_error(truncated, ["spikes.bin", "truncated header"], "spikes.bin cut in header")
        with open(spikes, "wb") as f:
            f.write(b"VLSPIKE0" + blob[8:])
        expect_error(truncated, ["spikes.bin", "byte 0", "magic"], "bad magic")
        bad_index = bytearray(blob)
        header_end = 20  # magic, h_ms, n_pop; then per population name_len, name, size
        for _ in range(struct.unpack_from("<I", blob, 16)[0]):
            header_end += 8 + struct.unpack_from("<I", blob, header_end)[0]
        struct.pack_into("<I", bad_index, header_end + 4, 5000)  # index 5000 >= any pop size
        with open(spikes, "wb") as f:
            f.write(bytes(bad_index))
        expect_error(truncated, ["spikes.bin", f"byte {header_end}", "record 0", "index 5000"],
                     "out-of-range spike index")

        # 5. Malformed value in trials.csv (line 3 = trial 2, column 2 = mae).
        malformed = os.path.join(tmp, "malformed")
        shutil.copytree(full, malformed)
        trials = os.path.join(malformed, "trials.csv")
        with open(trials) as f:
            lines = f.read().split("\n")
        fields = lines[2].split(",")
        fields[1] = "3.1x"
        lines[2] = ",".join(fields)
        with open(trials, "w") as f:
            f.write("\n".join(lines))
        expect_error(malformed, ["trials.csv:3:2", "'mae'", "'3.1x'"], "malformed trials.csv")

        # 6. A header lacking a required column of cycles.csv.
        with open(os.path.join(full, "cycles.csv")) as f:
            text = f.read()
        nohead = os.path.join(tmp, "nohead")
        shutil.copytree(full, nohead)
        with open(os.path.join(nohead, "cycles.csv"), "w") as f:
            f.write(text.replace(",v_e,", ",v_eye,", 1))
        expect_error(nohead, ["cycles.csv:1", "v_e"], "cycles.csv without v_e")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"{passed} passed, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
