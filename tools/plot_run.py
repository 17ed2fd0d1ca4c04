#!/usr/bin/python3
"""Draws the figures of one r-VOR run directory (Naveros et al., IROS 2018, Figs. 3A-3D and 4).

Usage: tools/plot_run.py RUN_DIR [--out DIR]

Reads RUN_DIR/{summary.json, trials.csv, cycles.csv, spikes.bin} (format: docs/run_outputs.md) and
writes PNG files into RUN_DIR/figures/ (or DIR). Needs only python3, numpy and matplotlib (Agg).
The shebang names Debian's interpreter on purpose: a python3 earlier in PATH (e.g. pyenv) may not
see python3-matplotlib.

Exit status: 0 figures written; 2 a required file is missing or malformed (the message names the
file and the line/column or byte offset); 1 unexpected failure.
"""

import argparse
import io
import json
import math
import os
import sys

try:
    import numpy as np
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle
    from matplotlib.ticker import MaxNLocator
except ImportError as import_error:
    sys.stderr.write(
        f"plot_run: error: {import_error}; needs numpy and matplotlib "
        "(Debian: apt-get install python3-numpy python3-matplotlib; run with /usr/bin/python3)\n"
    )
    sys.exit(2)

# Run layout constants (docs/model.md §1.2/1.3): 10 ms windows, 100 windows per 1 s trial.
WINDOW_S = 0.01
WINDOWS_PER_TRIAL = 100
TRIAL_MS = 1000.0

SPIKE_MAGIC = b"VLSPIKE1"
SPIKE_RECORD = np.dtype([("tick", "<u4"), ("index", "<u4"), ("pop", "<u2"), ("mult", "<u2")])
MAX_POPULATIONS = 64
MAX_NAME_LEN = 64

TRIALS_REQUIRED = [
    "trial", "mae", "vor_gain", "vor_phase_deg", "rate_mf", "rate_goc", "rate_grc", "rate_pc",
    "rate_vn", "rate_cf", "rate_pc_ag", "rate_pc_an", "rate_vn_ag", "rate_vn_an", "rate_cf_ag",
    "rate_cf_an",
]
TRIALS_WEIGHTS = ["w_pfpc_ag_mean", "w_pfpc_an_mean", "w_mfvn_ag_mean", "w_mfvn_an_mean"]
CYCLES_REQUIRED = [
    "window", "t_s", "p_h", "v_h", "p_e", "v_e", "cmd_head", "cmd_eye", "r_ag", "r_an", "e",
]

COLOR_HEAD = "black"
COLOR_HEAD_RAY = "0.45"
COLOR_EYE = "tab:blue"
COLOR_GAZE = "tab:red"
COLOR_AG = "tab:blue"  # agonist micro-complex, local 0-99: drives positive eye velocity
COLOR_AN = "tab:red"  # antagonist micro-complex, local 100-199


class RunFormatError(Exception):
    """A required run file is missing or malformed; the message names file and position."""


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


def require_file(path):
    if not os.path.isfile(path):
        raise RunFormatError(f"{path}: required file not found")


def load_summary(path, notes):
    """Returns the parsed summary.json, or None (with a note) if the file is absent."""
    if not os.path.isfile(path):
        notes.append(f"{os.path.basename(path)} not found: status unknown")
        return None
    with open(path, "r", encoding="utf-8") as f:
        text = f.read()
    try:
        summary = json.loads(text)
    except json.JSONDecodeError as err:
        raise RunFormatError(
            f"{path}:{err.lineno}:{err.colno}: invalid JSON: {err.msg}") from None
    if not isinstance(summary, dict):
        raise RunFormatError(f"{path}:1:1: expected a JSON object, got {type(summary).__name__}")
    status = summary.get("status")
    if status not in ("completed", "aborted"):
        raise RunFormatError(
            f"{path}: field 'status' is {status!r}, expected \"completed\" or \"aborted\"")
    return summary


def _locate_csv_error(path, lines, header, first_data_line):
    """Scans the rows one by one to name the first bad line/column (slow path, errors only)."""
    for offset, line in enumerate(lines):
        line_no = first_data_line + offset
        fields = line.split(",")
        if len(fields) != len(header):
            raise RunFormatError(
                f"{path}:{line_no}: {len(fields)} fields, expected {len(header)} "
                "(as in the header)")
        for col, (name, value) in enumerate(zip(header, fields), start=1):
            try:
                float(value)
            except ValueError:
                raise RunFormatError(
                    f"{path}:{line_no}:{col} (column '{name}'): value {value.strip()!r} "
                    "is not a number") from None
    raise RunFormatError(f"{path}: could not be parsed as comma-separated numbers")


def load_csv(path, required, notes):
    """Reads a header + numeric rows CSV. Returns (header list, dict name -> float64 column).

    A last line without its newline that does not parse (a run killed mid-write) is dropped with a
    note; every other malformed row is an error naming the line and column.
    """
    require_file(path)
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        text = f.read()
    if not text.strip():
        raise RunFormatError(f"{path}:1: file is empty, expected a header line")
    all_lines = text.split("\n")
    complete_last_line = text.endswith("\n")
    if complete_last_line:
        all_lines = all_lines[:-1]
    header = [h.strip() for h in all_lines[0].split(",")]
    seen = set()
    for col, name in enumerate(header, start=1):
        if not name:
            raise RunFormatError(f"{path}:1:{col}: empty column name in the header")
        if name in seen:
            raise RunFormatError(f"{path}:1:{col}: duplicate column '{name}'")
        seen.add(name)
    missing = [name for name in required if name not in seen]
    if missing:
        raise RunFormatError(f"{path}:1: header lacks required column(s) {', '.join(missing)}")
    rows = all_lines[1:]
    while rows and not rows[-1].strip():
        rows.pop()
    if rows and not complete_last_line:
        last = rows[-1].split(",")
        try:
            if len(last) != len(header):
                raise ValueError
            [float(v) for v in last]
        except ValueError:
            notes.append(f"{os.path.basename(path)}: dropped incomplete last line {len(rows) + 1}")
            rows.pop()
    if not rows:
        return header, {name: np.zeros(0) for name in header}
    try:
        with np.errstate(all="ignore"):
            data = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=",", ndmin=2,
                              dtype=np.float64)
    except ValueError:
        _locate_csv_error(path, rows, header, first_data_line=2)
    if data.shape[1] != len(header):
        _locate_csv_error(path, rows, header, first_data_line=2)
    return header, {name: data[:, i] for i, name in enumerate(header)}


def check_consecutive(path, values, first, name):
    """The run's index column (window or trial) must count up by one from `first`."""
    expected = first + np.arange(values.size)
    bad = np.nonzero(values != expected)[0]
    if bad.size:
        i = int(bad[0])
        raise RunFormatError(
            f"{path}:{i + 2} (column '{name}'): value {values[i]:g}, expected {expected[i]} "
            f"({name} must count up by one from {first})")


class Spikes:
    """spikes.bin content: h_ms, populations [(name, size)], records (structured array)."""

    def __init__(self, h_ms, populations, records):
        self.h_ms = h_ms
        self.populations = populations
        self.records = records
        self._by_pop = {}

    def population(self, name):
        """(pop id, size) of a population, or None if the file has no such population."""
        for pop_id, (pop_name, size) in enumerate(self.populations):
            if pop_name == name:
                return pop_id, size
        return None

    def of(self, name):
        """(time_ms, local index, multiplicity) arrays of one population, cached."""
        if name not in self._by_pop:
            pop_id, _ = self.population(name)
            sel = self.records[self.records["pop"] == pop_id]
            self._by_pop[name] = (sel["tick"].astype(np.float64) * self.h_ms,
                                  sel["index"].astype(np.int64), sel["mult"].astype(np.int64))
        return self._by_pop[name]


def load_spikes(path):
    require_file(path)
    with open(path, "rb") as f:
        blob = f.read()

    def need(offset, count, what):
        if offset + count > len(blob):
            raise RunFormatError(
                f"{path}: truncated header at byte {offset}: {what} needs {count} bytes, "
                f"only {len(blob) - offset} left (file size {len(blob)})")

    need(0, 8, "magic")
    if blob[:8] != SPIKE_MAGIC:
        raise RunFormatError(f"{path}: byte 0: magic {blob[:8]!r}, expected {SPIKE_MAGIC!r}")
    need(8, 12, "h_ms (float64) and n_pop (uint32)")
    h_ms = float(np.frombuffer(blob, "<f8", 1, 8)[0])
    n_pop = int(np.frombuffer(blob, "<u4", 1, 16)[0])
    if not (math.isfinite(h_ms) and h_ms > 0.0):
        raise RunFormatError(f"{path}: byte 8: h_ms = {h_ms}, expected a positive step in ms")
    if not 1 <= n_pop <= MAX_POPULATIONS:
        raise RunFormatError(f"{path}: byte 16: n_pop = {n_pop}, expected 1..{MAX_POPULATIONS}")
    offset = 20
    populations = []
    for p in range(n_pop):
        need(offset, 4, f"name_len of population {p}")
        name_len = int(np.frombuffer(blob, "<u4", 1, offset)[0])
        if not 1 <= name_len <= MAX_NAME_LEN:
            raise RunFormatError(
                f"{path}: byte {offset}: name_len of population {p} = {name_len}, "
                f"expected 1..{MAX_NAME_LEN}")
        offset += 4
        need(offset, name_len + 4, f"name and size of population {p}")
        try:
            name = blob[offset:offset + name_len].decode("ascii")
        except UnicodeDecodeError:
            raise RunFormatError(
                f"{path}: byte {offset}: name of population {p} is not ASCII") from None
        offset += name_len
        size = int(np.frombuffer(blob, "<u4", 1, offset)[0])
        offset += 4
        populations.append((name, size))
    body = len(blob) - offset
    if body % SPIKE_RECORD.itemsize:
        n_full = body // SPIKE_RECORD.itemsize
        raise RunFormatError(
            f"{path}: truncated: {body} bytes of spike records after the header (which ends at "
            f"byte {offset}) is not a multiple of {SPIKE_RECORD.itemsize}; record {n_full} at byte "
            f"{offset + n_full * SPIKE_RECORD.itemsize} is incomplete")
    records = np.frombuffer(blob, SPIKE_RECORD, body // SPIKE_RECORD.itemsize, offset)
    sizes = np.array([size for _, size in populations], dtype=np.int64)
    bad_pop = records["pop"] >= n_pop
    bad = bad_pop.copy()
    bad[~bad_pop] = records["index"][~bad_pop] >= sizes[records["pop"][~bad_pop]]
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        r = records[i]
        what = (f"pop {r['pop']} >= n_pop {n_pop}" if r["pop"] >= n_pop else
                f"index {r['index']} >= size {sizes[r['pop']]} of {populations[r['pop']][0]}")
        raise RunFormatError(
            f"{path}: byte {offset + i * SPIKE_RECORD.itemsize}: spike record {i}: {what}")
    return Spikes(h_ms, populations, records)


# ---------------------------------------------------------------------------------------------
# Selection and metrics
# ---------------------------------------------------------------------------------------------


def choose_trials(n_trials):
    """First, ~20th (docs/model.md §8.1: 'middle, ~20 s') and last trial, without duplicates."""
    if n_trials <= 0:
        return []
    middle = 20 if n_trials >= 21 else (n_trials + 1) // 2
    chosen = []
    for k in (1, middle, n_trials):
        if k not in chosen:
            chosen.append(k)
    return chosen


def trial_slice(k):
    """Window rows of trial k (1-based): windows 100(k-1) .. 100k-1."""
    return slice(WINDOWS_PER_TRIAL * (k - 1), WINDOWS_PER_TRIAL * k)


def trial_ms_range(k):
    return (k - 1) * TRIAL_MS, k * TRIAL_MS


def group_rate_hz(spikes, name, k, lo, hi):
    """Mean rate (Hz) of local cells [lo, hi) of a population in trial k, multiplicity counted."""
    t_ms, index, mult = spikes.of(name)
    t0, t1 = trial_ms_range(k)
    sel = (t_ms >= t0) & (t_ms < t1) & (index >= lo) & (index < hi)
    return float(mult[sel].sum()) / ((hi - lo) * TRIAL_MS / 1000.0)


def trial_label(k, n_trials, partial):
    stage = {1: "first"}.get(k, "last" if k == n_trials else "middle")
    return f"trial {k} ({stage}{', partial' if partial else ''})"


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------


def save(fig, out_dir, name, written):
    path = os.path.join(out_dir, name)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)


def fig3a_mae(trials, chosen, title, out_dir, written):
    k = trials["trial"]
    mae = trials["mae"]
    fig, (ax, ax_gain) = plt.subplots(2, 1, figsize=(8, 7), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    ax.plot(k, mae, "o-", color="tab:purple", ms=4, lw=1.5, label="MAE")
    for c in chosen:
        ax.axvline(c, color="0.6", lw=0.8, ls=":")
    ax.set_ylabel("MAE  |v_h + v_e|  (rad/s)")
    ax.set_ylim(0.0, max(1e-9, float(np.nanmax(mae))) * 1.08)
    ax.grid(alpha=0.3)
    ax.set_title(f"Fig. 3A  Mean absolute VOR error per trial\n{title}", fontsize=11)
    mae_1 = float(mae[0])
    ax_norm = ax.twinx()
    if mae_1 > 0 and math.isfinite(mae_1):
        # Same curve read in units of MAE_1: the twin axis is the left axis rescaled.
        lo, hi = ax.get_ylim()
        ax_norm.set_ylim(lo / mae_1, hi / mae_1)
        ax_norm.set_ylabel("normalised MAE  (MAE / MAE$_1$)")
    else:
        ax_norm.set_yticks([])
        ax_norm.set_ylabel("normalised MAE undefined (MAE$_1$ = 0)")
    ax.legend(loc="upper right")

    ax_gain.plot(k, trials["vor_gain"], "s-", color="tab:green", ms=3, lw=1.2, label="VOR gain")
    ax_gain.axhline(1.0, color="tab:green", lw=0.8, ls="--", alpha=0.6)
    ax_gain.set_ylabel("VOR gain  |V$_{-e}$| / |V$_h$|", color="tab:green")
    ax_gain.set_xlabel("trial (1 s each)")
    ax_gain.grid(alpha=0.3)
    ax_phase = ax_gain.twinx()
    ax_phase.plot(k, trials["vor_phase_deg"], "^-", color="tab:orange", ms=3, lw=1.0,
                  label="VOR phase")
    ax_phase.set_ylabel("VOR phase (deg)", color="tab:orange")
    lines = ax_gain.get_lines()[:1] + ax_phase.get_lines()
    ax_gain.legend(lines, [ln.get_label() for ln in lines], loc="upper left")
    ax_gain.set_xlim(0.5, max(1.5, float(k[-1]) + 0.5))
    ax_gain.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.tight_layout()
    save(fig, out_dir, "fig3a_mae.png", written)


def fig3b_velocities(cycles, chosen, n_trials, title, out_dir, written):
    fig, axes = plt.subplots(1, len(chosen), figsize=(max(8.0, 4.6 * len(chosen)), 4.2),
                             sharey=True, squeeze=False)
    axes = axes[0]
    for ax, k in zip(axes, chosen):
        rows = trial_slice(k)
        t = cycles["t_s"][rows]
        v_h = cycles["v_h"][rows]
        v_e = cycles["v_e"][rows]
        partial = t.size < WINDOWS_PER_TRIAL
        ax.plot(t, v_h, color=COLOR_HEAD, lw=1.6, label="head v$_h$")
        ax.plot(t, v_e, color=COLOR_EYE, lw=1.6, label="eye v$_e$")
        ax.plot(t, -v_e, color=COLOR_EYE, lw=1.2, ls="--", label="$-$v$_e$")
        ax.axhline(0.0, color="0.7", lw=0.6)
        mae = float(np.mean(np.abs(v_h + v_e))) if t.size else float("nan")
        ax.set_title(f"{trial_label(k, n_trials, partial)}\nMAE = {mae:.2f} rad/s", fontsize=10)
        ax.set_xlabel("time t (s)")
        ax.set_xlim(k - 1, k)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("velocity (rad/s)")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"Fig. 3B  Head and eye velocity\n{title}", fontsize=11)
    fig.tight_layout()
    save(fig, out_dir, "fig3b_velocities.png", written)


def raster(ax, spikes, name, k, groups, marker_size):
    """Draws one population's spikes in trial k; groups = [(lo, hi, color, label)] local ranges."""
    info = spikes.population(name)
    t0, t1 = trial_ms_range(k)
    ax.set_xlim(t0 / 1000.0, t1 / 1000.0)
    if info is None:
        ax.text(0.5, 0.5, f"{name} not recorded", ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
        return ""
    _, size = info
    t_ms, index, _ = spikes.of(name)
    in_trial = (t_ms >= t0) & (t_ms < t1)
    rates = []
    for lo, hi, color, label in groups:
        hi = min(hi, size)
        if lo >= hi:
            continue
        sel = in_trial & (index >= lo) & (index < hi)
        ax.axhspan(lo - 0.5, hi - 0.5, color=color, alpha=0.07, lw=0)
        ax.plot(t_ms[sel] / 1000.0, index[sel], ls="none", marker=".", ms=marker_size,
                mew=0, color=color, label=label)
        rates.append(f"{label.split(' (')[0]} {group_rate_hz(spikes, name, k, lo, hi):.1f}")
    ax.set_ylim(-0.5, size - 0.5)
    return ", ".join(rates) + " Hz"


def fig_rasters(spikes, chosen, n_trials, partial_last, title, rows_spec, fig_title, out_dir,
                file_name, written, notes):
    """rows_spec: [(population name, y label, groups, marker size)]; one column per chosen trial.

    Skipped with a note if spikes.bin has none of the populations.
    """
    names = [name for name, _, _, _ in rows_spec]
    if not any(spikes.population(name) for name in names):
        notes.append(f"spikes.bin has no {', '.join(names)} population: {file_name} skipped")
        return
    n_rows, n_cols = len(rows_spec), len(chosen)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(max(8.0, 4.6 * n_cols), 2.7 * n_rows + 0.8),
                             squeeze=False)
    for col, k in enumerate(chosen):
        for row, (name, ylabel, groups, ms) in enumerate(rows_spec):
            ax = axes[row][col]
            rates = raster(ax, spikes, name, k, groups, ms)
            heading = f"{name}: {rates}" if rates else name
            if row == 0:
                partial = partial_last and k == chosen[-1]
                heading = f"{trial_label(k, n_trials, partial)}\n{heading}"
            ax.set_title(heading, fontsize=9)
            if col == 0:
                ax.set_ylabel(ylabel)
            if row == n_rows - 1:
                ax.set_xlabel("time t (s)")
            else:
                ax.tick_params(labelbottom=False)
    handles, labels = [], []
    for ax in axes[:, 0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        fig.legend(handles, labels, loc="upper right", ncol=len(labels), markerscale=8,
                   fontsize=8, frameon=False)
    fig.suptitle(f"{fig_title}\n{title}", fontsize=11, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    save(fig, out_dir, file_name, written)


MICRO_COMPLEXES = [(0, 100, COLOR_AG, "agonist (local 0-99)"),
                   (100, 200, COLOR_AN, "antagonist (100-199)")]


def fig3c_rasters(spikes, chosen, n_trials, partial_last, title, out_dir, written, notes):
    rows_spec = [
        ("IO", "CF (IO) cell", MICRO_COMPLEXES, 2.0),
        ("PC", "PC cell", MICRO_COMPLEXES, 1.2),
        ("VN", "VN cell", MICRO_COMPLEXES, 1.2),
    ]
    fig_rasters(spikes, chosen, n_trials, partial_last, title, rows_spec,
                "Fig. 3C  CF, PC and VN spikes (mean rates per micro-complex)", out_dir,
                "fig3c_rasters.png", written, notes)


def fig3d_rasters(spikes, chosen, n_trials, partial_last, title, out_dir, written, notes):
    rows_spec = [
        ("MF", "MF cell", [(0, 50, "tab:green", "MF position"),
                           (50, 100, "tab:purple", "MF velocity")], 1.5),
        ("GoC", "GoC cell", [(0, 100, "tab:brown", "GoC")], 1.5),
        ("GrC", "GrC cell", [(0, 2000, "0.2", "GrC")], 0.8),
    ]
    fig_rasters(spikes, chosen, n_trials, partial_last, title, rows_spec,
                "Fig. 3D  MF, GoC and GrC spikes (mean rates)", out_dir, "fig3d_rasters.png",
                written, notes)


def page_direction(yaw_rad):
    """Top view with the face's forward direction up the page and z towards the viewer.

    Model frame (docs/model.md §7.1): x backward, y right, z up, so forward = -x points up and +y points
    right on the page; a positive (counter-clockwise) yaw turns the ray to the left.
    Returns (page_right, page_up) = (y, -x) of the unit direction.
    """
    return -np.sin(yaw_rad), np.cos(yaw_rad)


def degrees_label(angle_rad):
    degrees = round(math.degrees(angle_rad))
    return f"{degrees:+d}°" if degrees else "0°"


def draw_head(ax, p_h, p_e):
    """One top-view snapshot: head disc with nose and eyes, head ray (grey) and gaze ray (red)."""
    hx, hy = page_direction(p_h)
    gx, gy = page_direction(p_h + p_e)
    ax.plot([0, 0], [0, 1.15], color="0.6", lw=0.8, ls=":")  # straight ahead at yaw 0
    ax.add_patch(Circle((0, 0), 0.32, fc="0.92", ec="0.4", lw=1.0))
    ax.plot([0.32 * hx], [0.32 * hy], marker="o", ms=5, color="0.4")  # nose
    for side in (-1.0, 1.0):  # eyes either side of the nose, pupils shifted along the gaze
        ex, ey = 0.2 * np.array(page_direction(p_h + side * 0.6))
        ax.add_patch(Circle((ex, ey), 0.07, fc="white", ec="0.3", lw=0.8))
        ax.add_patch(Circle((ex + 0.035 * gx, ey + 0.035 * gy), 0.03, fc="black", lw=0))
    ax.annotate("", xy=(1.0 * hx, 1.0 * hy), xytext=(0, 0),
                arrowprops=dict(arrowstyle="-|>", color=COLOR_HEAD_RAY, lw=3.5,
                                mutation_scale=18))
    ax.annotate("", xy=(1.1 * gx, 1.1 * gy), xytext=(0, 0),
                arrowprops=dict(arrowstyle="-|>", color=COLOR_GAZE, lw=1.6, mutation_scale=14))
    ax.set_xlim(-1.15, 1.15)
    ax.set_ylim(-0.4, 1.2)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def fig4_topview(cycles, first, last, n_trials, title, out_dir, written):
    # Snapshots where the head is far from straight ahead (p_h = -0.8 sin(2 pi t), docs/model.md §6.1):
    # a quarter and an eighth of a period on either side.
    phases = [0.125, 0.25, 0.625, 0.75]
    stages = [(first, "before learning"), (last, "after learning")] if last != first else [
        (first, "single trial")]
    fig = plt.figure(figsize=(15, 3.1 * len(stages) + 0.9))
    n_cols = len(phases) + 1
    for row, (k, stage) in enumerate(stages):
        rows = trial_slice(k)
        p_h = cycles["p_h"][rows]
        p_e = cycles["p_e"][rows]
        t = cycles["t_s"][rows]
        for col, phase in enumerate(phases):
            ax = fig.add_subplot(len(stages), n_cols, row * n_cols + col + 1)
            n = int(round(phase * WINDOWS_PER_TRIAL))
            if col == 0:
                ax.set_ylabel(f"trial {k}\n{stage}", fontsize=10)
            if n >= t.size:
                ax.text(0.5, 0.5, f"t = {k - 1 + phase:.2f} s\nnot reached (run ended)",
                        ha="center", va="center", transform=ax.transAxes, fontsize=9)
                ax.axis("off")
                continue
            draw_head(ax, p_h[n], p_e[n])
            ax.set_title(f"t = {t[n]:.2f} s\nhead {degrees_label(p_h[n])}, "
                         f"gaze {degrees_label(p_h[n] + p_e[n])}", fontsize=9)
        ax = fig.add_subplot(len(stages), n_cols, row * n_cols + n_cols, projection="polar")
        # Polar trace: angle = direction (forward up, +yaw to the left), radius = time in trial.
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(1)
        ax.set_thetamin(-90)
        ax.set_thetamax(90)
        r = t - (k - 1) + 0.25
        ax.plot(p_h, r, color=COLOR_HEAD_RAY, lw=3.0, label="head p$_h$")
        ax.plot(p_h + p_e, r, color=COLOR_GAZE, lw=1.4, label="gaze p$_h$+p$_e$")
        ax.set_rorigin(0)
        ax.set_rlim(0, 1.3)
        ax.set_rticks([0.25, 0.75, 1.25])
        ax.set_yticklabels(["0 s", "0.5 s", "1 s"], fontsize=7)
        ax.set_title(f"trial {k}: direction vs time in trial\n(radius = time)", fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(plt.Line2D([], [], color="0.6", lw=0.8, ls=":"))
    labels.append("straight ahead (yaw 0)")
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.suptitle("Fig. 4  Top view (from above, face forward = up): head and gaze direction; "
                 f"+yaw turns left\n{title}", fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 0.96))
    save(fig, out_dir, "fig4_topview.png", written)


def fig_weights(trials, title, out_dir, written):
    k = trials["trial"]
    fig, (ax_pf, ax_mf) = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
    for ax, prefix, what in ((ax_pf, "w_pfpc", "PF–PC (GrC→PC)"),
                             (ax_mf, "w_mfvn", "MF–VN")):
        ax.plot(k, trials[f"{prefix}_ag_mean"], "o-", ms=3, color=COLOR_AG, label="agonist")
        ax.plot(k, trials[f"{prefix}_an_mean"], "o-", ms=3, color=COLOR_AN, label="antagonist")
        ax.set_title(f"mean {what} weight at trial end", fontsize=10)
        ax.set_xlabel("trial")
        ax.set_ylabel("weight (nS)")
        ax.grid(alpha=0.3)
        ax.legend()
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    fig.suptitle(f"Plastic weights per micro-complex\n{title}", fontsize=11)
    fig.tight_layout()
    save(fig, out_dir, "weights.png", written)


def fig_rates(trials, title, out_dir, written):
    k = trials["trial"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for ax, name, what in ((axes[0][0], "cf", "CF (IO)"), (axes[0][1], "pc", "PC"),
                           (axes[1][0], "vn", "VN")):
        ax.plot(k, trials[f"rate_{name}_ag"], "o-", ms=3, color=COLOR_AG, label="agonist")
        ax.plot(k, trials[f"rate_{name}_an"], "o-", ms=3, color=COLOR_AN, label="antagonist")
        ax.plot(k, trials[f"rate_{name}"], "-", lw=2.5, color="0.3", alpha=0.5, label="all")
        ax.set_title(f"{what} mean rate per trial", fontsize=10)
        ax.legend(fontsize=8)
    ax_in = axes[1][1]
    for col, label, color in (("rate_mf", "MF", "tab:green"), ("rate_goc", "GoC", "tab:brown"),
                              ("rate_grc", "GrC", "0.3")):
        ax_in.plot(k, trials[col], "o-", ms=3, color=color, label=label)
    ax_in.set_ylim(bottom=0.0)
    ax_in.set_title("MF, GoC, GrC mean rate per trial (expected constant)", fontsize=10)
    ax_in.legend(fontsize=8)
    for ax in axes.flat:
        ax.set_ylabel("rate (Hz)")
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in axes[1]:
        ax.set_xlabel("trial")
    fig.suptitle(f"Population rates per trial\n{title}", fontsize=11)
    fig.tight_layout()
    save(fig, out_dir, "rates_per_trial.png", written)


# ---------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------


def plot_run(run_dir, out_dir):
    """Reads the run and writes the figures. Returns (summary line, notes, written paths)."""
    notes = []
    if not os.path.isdir(run_dir):
        raise RunFormatError(f"{run_dir}: run directory not found")
    summary = load_summary(os.path.join(run_dir, "summary.json"), notes)
    trials_path = os.path.join(run_dir, "trials.csv")
    cycles_path = os.path.join(run_dir, "cycles.csv")
    spikes_path = os.path.join(run_dir, "spikes.bin")
    for path in (trials_path, cycles_path, spikes_path):
        require_file(path)
    trials_header, trials = load_csv(trials_path, TRIALS_REQUIRED, notes)
    _, cycles = load_csv(cycles_path, CYCLES_REQUIRED, notes)
    spikes = load_spikes(spikes_path)
    check_consecutive(trials_path, trials["trial"], 1, "trial")
    check_consecutive(cycles_path, cycles["window"], 0, "window")

    n_trials = int(trials["trial"].size)
    n_windows = int(cycles["window"].size)
    if n_windows == 0:
        raise RunFormatError(f"{cycles_path}: no windows after the header: nothing to plot")
    status = summary["status"] if summary else "unknown"
    if summary and status == "aborted":
        notes.append(f"run aborted at window {summary.get('aborted_window', '?')}: "
                     f"{summary.get('error', 'no error message')}")
    if summary and summary.get("trials") not in (None, n_trials):
        notes.append(f"summary.json says {summary.get('trials')} trials, trials.csv has {n_trials}")
    full_trials_in_cycles = n_windows // WINDOWS_PER_TRIAL
    if full_trials_in_cycles < n_trials:
        notes.append(f"cycles.csv covers only {full_trials_in_cycles} full trials, "
                     f"trials.csv has {n_trials}")
    # Traces exist for every trial that cycles.csv started, the last one possibly partial.
    n_trace_trials = -(-n_windows // WINDOWS_PER_TRIAL)
    partial_last = n_windows % WINDOWS_PER_TRIAL != 0
    if partial_last:
        notes.append(f"trial {n_trace_trials} is partial ({n_windows % WINDOWS_PER_TRIAL} of "
                     f"{WINDOWS_PER_TRIAL} windows in cycles.csv)")
    if status != "completed":
        notes.append(f"plotting the {n_trials} complete trial(s) that exist")
    chosen = choose_trials(n_trace_trials)

    seed = summary.get("seed", "?") if summary else "?"
    title = (f"{os.path.basename(os.path.abspath(run_dir))}: {status}, {n_trials} trials, "
             f"seed {seed}")
    os.makedirs(out_dir, exist_ok=True)
    written = []
    if n_trials > 0:
        fig3a_mae(trials, choose_trials(n_trials), title, out_dir, written)
    else:
        notes.append("no complete trial: fig3a_mae.png, rates and weights skipped")
    fig3b_velocities(cycles, chosen, n_trace_trials, title, out_dir, written)
    fig3c_rasters(spikes, chosen, n_trace_trials, partial_last, title, out_dir, written, notes)
    fig3d_rasters(spikes, chosen, n_trace_trials, partial_last, title, out_dir, written, notes)
    fig4_topview(cycles, chosen[0], chosen[-1], n_trace_trials, title, out_dir, written)
    if n_trials > 0:
        fig_rates(trials, title, out_dir, written)
        if all(col in trials_header for col in TRIALS_WEIGHTS):
            fig_weights(trials, title, out_dir, written)
        else:
            notes.append("trials.csv has no w_* columns: weights.png skipped")

    if n_trials > 0:
        mae_1, mae_n = float(trials["mae"][0]), float(trials["mae"][-1])
        ratio = f" ({mae_n / mae_1:.2f}x)" if mae_1 > 0 else ""
        line = (f"{run_dir}: {status}, {n_trials} trials, MAE {mae_1:.3f} -> {mae_n:.3f} rad/s"
                f"{ratio}, VOR gain {float(trials['vor_gain'][-1]):.2f}, CF rate "
                f"{float(trials['rate_cf'][0]):.1f} -> {float(trials['rate_cf'][-1]):.1f} Hz, "
                f"{len(written)} figures")
    else:
        line = (f"{run_dir}: {status}, 0 complete trials, {n_windows} windows, "
                f"{len(written)} figures")
    return line, notes, written


def main(argv):
    parser = argparse.ArgumentParser(description="Draw the r-VOR figures of one run directory.")
    parser.add_argument("run_dir", help="run directory (summary.json, trials.csv, cycles.csv, "
                        "spikes.bin; see docs/run_outputs.md)")
    parser.add_argument("--out", help="output directory (default RUN_DIR/figures)")
    args = parser.parse_args(argv)
    out_dir = args.out or os.path.join(args.run_dir, "figures")
    try:
        line, notes, written = plot_run(args.run_dir, out_dir)
    except RunFormatError as err:
        sys.stderr.write(f"plot_run: error: {err}\n")
        return 2
    print(line)
    for note in notes:
        print(f"  note: {note}")
    for path in written:
        print(f"  wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
