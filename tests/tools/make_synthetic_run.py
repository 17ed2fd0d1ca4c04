#!/usr/bin/python3
"""Writes a small synthetic r-VOR run directory in the exact format of docs/run_outputs.md.

The numbers are not a simulation: head motion follows the head TF's target (docs/model.md §6.1), the eye
compensates with a gain that grows from trial to trial, MF and CF rates follow the
transfer functions (6.2, 6.3), and spikes are seeded Poisson draws from simple rate profiles.
It exists so that tools/plot_run.py can be tested (and looked at) without running the
co-simulation.

Usage: make_synthetic_run.py OUT_DIR [--trials N] [--windows W] [--aborted] [--no-weights]
                             [--seed S]
"""

import argparse
import json
import math
import os
import struct
import sys

import numpy as np

H_MS = 0.5
TICKS_PER_WINDOW = 20  # 10 ms window / 0.5 ms step
WINDOWS_PER_TRIAL = 100
POPULATIONS = [("MF", 100), ("GoC", 100), ("GrC", 2000), ("PC", 200), ("VN", 200), ("IO", 200)]
HEAD_AMPLITUDE_RAD = 0.8
HEAD_VELOCITY_AMPLITUDE = 0.8 * 2 * 3.141592  # rad/s, docs/model.md §6.1


def learned_gain(trial_index, n_trials):
    """VOR gain reached in trial k (1-based): near 0 at the start, ~0.9 at the end."""
    x = (trial_index - 1) / max(1, n_trials - 1)
    return 0.9 / (1.0 + math.exp(-10.0 * (x - 0.4)))


def mf_rates_hz(p_h, v_h):
    """docs/model.md §6.2: 50 position + 50 velocity Gaussian receptive fields, 600 Hz peak."""
    mu = np.arange(50) / 50.0 + 0.01
    x_p = np.clip((p_h + 0.8) / 1.6, 0.0, 1.0)
    x_v = np.clip((v_h + 0.8 * 2 * 3.14) / (1.6 * 2 * 3.14), 0.0, 1.0)
    pos = 600.0 * np.exp(-((x_p - mu) ** 2) / (2 * 0.02**2))
    vel = 600.0 * np.exp(-((x_v - mu) ** 2) / (2 * 0.02**2))
    return np.concatenate([pos, vel])


def cf_rates_hz(e):
    """docs/model.md §6.3: ramp over the 100 cells of the active group, 1 Hz elsewhere."""
    ramp = np.clip(1.0 + 0.24 * (100.0 * abs(e) - np.arange(100)), 1.0, 25.0)
    rest = np.ones(100)
    return np.concatenate([ramp, rest]) if e < 0 else np.concatenate([rest, ramp])


def make_run(out_dir, n_trials, n_windows, aborted, weights, seed):
    rng = np.random.default_rng(seed)
    os.makedirs(out_dir, exist_ok=True)
    n = np.arange(n_windows)
    t_s = n * 0.01
    trial_of = n // WINDOWS_PER_TRIAL + 1
    gain = np.array([learned_gain(k, n_trials) for k in trial_of])
    p_h = -np.sin(2 * np.pi * t_s) * HEAD_AMPLITUDE_RAD
    v_h = -np.cos(2 * np.pi * t_s) * HEAD_VELOCITY_AMPLITUDE
    v_e = -gain * v_h + rng.normal(0.0, 0.05, n_windows)
    p_e = -gain * p_h
    e = 1.875 * (p_h + p_e) + 2.685740 * (v_h + v_e)
    cmd_head = v_h
    cmd_eye = 1.5 * v_e
    r_ag = 200.0 + 500.0 * np.maximum(0.0, v_e)
    r_an = 200.0 + 500.0 * np.maximum(0.0, -v_e)
    mf = np.array([mf_rates_hz(ph, vh) for ph, vh in zip(p_h, v_h)])
    cf = np.array([cf_rates_hz(x) for x in e])

    # Per-window rates (Hz) of every cell, population by population.
    phase = np.cos(2 * np.pi * t_s)[:, None]
    push = np.maximum(0.0, -v_h / HEAD_VELOCITY_AMPLITUDE)[:, None]
    pull = np.maximum(0.0, v_h / HEAD_VELOCITY_AMPLITUDE)[:, None]
    g = gain[:, None]
    rates = {
        "MF": mf,
        "GoC": 0.5 * mf,
        "GrC": 0.3 * np.repeat(mf, 20, axis=1),
        "PC": np.concatenate([np.repeat(60.0 * (1 + 0.5 * g * phase), 100, axis=1),
                              np.repeat(60.0 * (1 - 0.5 * g * phase), 100, axis=1)], axis=1),
        "VN": np.concatenate([np.repeat(10.0 + 100.0 * g * push, 100, axis=1),
                              np.repeat(10.0 + 100.0 * g * pull, 100, axis=1)], axis=1),
        "IO": cf,
    }
    parrots = {"MF", "IO"}  # parrots keep the Poisson multiplicity; LIF cells spike once a step
    records = []
    spike_counts = {name: np.zeros((0, size)) for name, size in POPULATIONS}  # per trial, cell
    # Drawn one trial at a time so that a 60-trial run fits in memory (GrC: 2000 x 2000 ticks).
    for first in range(0, n_windows, WINDOWS_PER_TRIAL):
        windows = slice(first, min(first + WINDOWS_PER_TRIAL, n_windows))
        for pop_id, (name, size) in enumerate(POPULATIONS):
            lam = np.repeat(rates[name][windows], TICKS_PER_WINDOW, axis=0) * H_MS / 1000.0
            draws = rng.poisson(lam)
            if name not in parrots:
                draws = np.minimum(draws, 1)
            tick, index = np.nonzero(draws)
            rec = np.zeros(tick.size, dtype=[("tick", "<u4"), ("index", "<u4"), ("pop", "<u2"),
                                             ("mult", "<u2")])
            rec["tick"] = tick + first * TICKS_PER_WINDOW
            rec["index"], rec["pop"] = index, pop_id
            rec["mult"] = draws[tick, index]
            records.append(rec)
            spike_counts[name] = np.vstack([spike_counts[name], draws.sum(axis=0)])
    records = np.concatenate(records)
    records = records[np.argsort(records["tick"], kind="stable")]

    with open(os.path.join(out_dir, "spikes.bin"), "wb") as f:
        f.write(b"VLSPIKE1")
        f.write(struct.pack("<dI", H_MS, len(POPULATIONS)))
        for name, size in POPULATIONS:
            f.write(struct.pack("<I", len(name)) + name.encode("ascii") + struct.pack("<I", size))
        f.write(records.tobytes())

    header = ["window", "t_s", "p_h", "v_h", "p_e", "v_e", "cmd_head", "cmd_eye", "r_ag", "r_an",
              "e"] + [f"mf_{i}" for i in range(100)] + [f"cf_{i}" for i in range(200)]
    columns = np.column_stack([n, t_s, p_h, v_h, p_e, v_e, cmd_head, cmd_eye, r_ag, r_an, e, mf,
                               cf])
    with open(os.path.join(out_dir, "cycles.csv"), "w") as f:
        f.write(",".join(header) + "\n")
        for row in columns:
            f.write(f"{int(row[0])}," + ",".join(f"{x:.6g}" for x in row[1:]) + "\n")

    def trial_rate(name, k, lo, hi):
        """Mean rate (Hz) of cells [lo, hi) in the 1 s trial k."""
        return float(spike_counts[name][k - 1, lo:hi].sum()) / (hi - lo)

    complete = n_windows // WINDOWS_PER_TRIAL
    trial_header = ["trial", "mae", "vor_gain", "vor_phase_deg", "rate_mf", "rate_goc",
                    "rate_grc", "rate_pc", "rate_vn", "rate_cf", "rate_pc_ag", "rate_pc_an",
                    "rate_vn_ag", "rate_vn_an", "rate_cf_ag", "rate_cf_an"]
    if weights:
        trial_header += ["w_pfpc_ag_mean", "w_pfpc_an_mean", "w_mfvn_ag_mean", "w_mfvn_an_mean"]
    summary_mae, summary_gain, summary_phase = [], [], []
    with open(os.path.join(out_dir, "trials.csv"), "w") as f:
        f.write(",".join(trial_header) + "\n")
        for k in range(1, complete + 1):
            w = slice((k - 1) * WINDOWS_PER_TRIAL, k * WINDOWS_PER_TRIAL)
            mae = float(np.mean(np.abs(v_h[w] + v_e[w])))
            basis = np.exp(-2j * np.pi * t_s[w])
            head, anti_eye = np.sum(v_h[w] * basis), np.sum(-v_e[w] * basis)
            vor_gain = abs(anti_eye) / abs(head)
            vor_phase = math.degrees(np.angle(anti_eye / head))
            row = [k, mae, vor_gain, vor_phase,
                   trial_rate("MF", k, 0, 100), trial_rate("GoC", k, 0, 100),
                   trial_rate("GrC", k, 0, 2000), trial_rate("PC", k, 0, 200),
                   trial_rate("VN", k, 0, 200), trial_rate("IO", k, 0, 200),
                   trial_rate("PC", k, 0, 100), trial_rate("PC", k, 100, 200),
                   trial_rate("VN", k, 0, 100), trial_rate("VN", k, 100, 200),
                   trial_rate("IO", k, 0, 100), trial_rate("IO", k, 100, 200)]
            if weights:
                x = learned_gain(k, n_trials)
                row += [0.005 * (1 - 0.3 * x), 0.005 * (1 - 0.1 * x), 0.001 + 0.004 * x,
                        0.001 + 0.001 * x]
            f.write(f"{k}," + ",".join(f"{v:.6g}" for v in row[1:]) + "\n")
            summary_mae.append(mae)
            summary_gain.append(vor_gain)
            summary_phase.append(vor_phase)

    summary = {
        "status": "aborted" if aborted else "completed",
        "trials": complete,
        "mae_per_trial": summary_mae,
        "vor_gain_per_trial": summary_gain,
        "vor_phase_deg_per_trial": summary_phase,
        "rates_hz_per_trial": {},
        "wall_seconds": 0.0,
        "sim_seconds": n_windows * 0.01,
        "real_time_factor": 0.0,
        "barrier_us": {"median": 0.0, "p99": 0.0},
        "stage_us": {},
        "seed": seed,
        "config_sha256": "synthetic",
        "spike_raster_sha256": "synthetic",
        "versions": {"generator": "tests/tools/make_synthetic_run.py"},
    }
    if aborted:
        summary["aborted_window"] = n_windows
        summary["error"] = "synthetic abort"
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return records.size


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir")
    parser.add_argument("--trials", type=int, default=5, help="trials of the planned run")
    parser.add_argument("--windows", type=int, help="windows written (default 100 per trial)")
    parser.add_argument("--aborted", action="store_true")
    parser.add_argument("--no-weights", action="store_true")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    n_windows = args.windows if args.windows is not None else WINDOWS_PER_TRIAL * args.trials
    n_records = make_run(args.out_dir, args.trials, n_windows, args.aborted, not args.no_weights,
                         args.seed)
    print(f"{args.out_dir}: {n_windows} windows, {n_records} spike records")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
