"""Labels and inferred states from simulated tracks, against the simulated truth; time per particle.

    python bench/tracks.py                               # 20 rollers per paper frequency, --infer
    python bench/tracks.py --n-per-frequency 50 --fps 30 --noise-um 0.3 --csv tracks_bench.csv
    python bench/tracks.py --no-infer --n-per-frequency 200          # labels only
    python bench/tracks.py --scheme paper      # tracks from the paper's integrator, fit with RK4

Rollers are drawn from the paper campaign's distribution (seed 20261213 by default, used by no
test), simulated for ``--duration-s`` and written as trackpy tables (frame, particle, x, y in
pixels, random start positions and first frames, Gaussian localisation noise), one table per
frequency. Each particle is then analysed on its own with ``analyze_tracks`` and timed
(time.perf_counter, after one warm-up call), so the time includes everything the command does
per particle. Prints the label agreement on the non-straight rollers, and with inference the
converged fraction (rms residual <= 1.5 x noise), the median errors of ‖m0‖, elevation and v0
on the converged ones, the predicted-label agreement, the time per particle and peak memory.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import pandas as pd

from mqr_discover.tracks import InferSettings, TracksSettings, analyze_tracks, simulate_tracks
from reference_model import CampaignDesign, SimulationSettings, simulate


def _truth(initial, scheme) -> pd.DataFrame:  # type: ignore[no-untyped-def]
    res = simulate(initial, settings=SimulationSettings(scheme=scheme))
    m = initial.m0_Am2
    norm = np.linalg.norm(m, axis=1)
    return pd.DataFrame(
        {
            "true_label": res.label_names,
            "true_norm": norm,
            "true_elevation": np.degrees(np.arcsin(m[:, 2] / norm)),
            "true_v0": initial.v0_um_s,
        },
        index=initial.roller_id,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-per-frequency", type=int, default=20)
    parser.add_argument("--fps", type=float, default=25.0)
    parser.add_argument("--noise-um", type=float, default=0.3)
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--fit-window-s", type=float, default=3.0)
    parser.add_argument("--pixel-size-um", type=float, default=0.65)
    parser.add_argument("--seed", type=int, default=20261213)
    parser.add_argument("--no-infer", action="store_true")
    parser.add_argument(
        "--scheme",
        choices=("rk4", "paper"),
        default="rk4",
        help="integrator of the simulated tracks and truth (the fit always uses RK4)",
    )
    parser.add_argument("--csv", help="write the per-roller results here")
    args = parser.parse_args()
    dt = 1.0 / args.fps
    n_frames = round(args.duration_s * args.fps) + 1
    initial = CampaignDesign(n_per_frequency=args.n_per_frequency).sample(args.seed)
    truth = _truth(initial, args.scheme)
    rows, times, cpu = [], [], []
    warm = True
    for f in sorted(set(initial.frequency_hz)):
        sel = initial.take(np.flatnonzero(initial.frequency_hz == f))
        table = simulate_tracks(
            sel,
            frame_interval_s=dt,
            n_frames=n_frames,
            noise_um=args.noise_um,
            pixel_size_um=args.pixel_size_um,
            seed=args.seed + int(1000 * f),
            scheme=args.scheme,
        )
        settings = TracksSettings(
            dt,
            args.pixel_size_um,
            float(f),
            infer=not args.no_infer,
            fit=InferSettings(fit_window_s=args.fit_window_s),
        )
        for _, one in table.groupby("particle"):
            if warm:  # compile / load the kernels once
                analyze_tracks(one, settings)
                warm = False
            start, start_cpu = time.perf_counter(), time.process_time()
            rows.append(analyze_tracks(one, settings).table)
            times.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
    result = pd.concat(rows).set_index("particle").join(truth)
    result["time_s"] = times
    result["cpu_time_s"] = cpu
    report(result, args)
    if args.csv:
        result.to_csv(args.csv)


def report(r: pd.DataFrame, args: argparse.Namespace) -> None:
    ns = r["true_label"] != "straight"
    print(
        f"{len(r)} rollers ({args.n_per_frequency} per paper frequency), {args.fps:g} frames/s, "
        f"{args.noise_um:g} um noise, {args.duration_s:g} s, seed {args.seed}, "
        f"tracks simulated with {args.scheme}"
    )
    agree = (r["label"] == r["true_label"])[ns]
    print(f"labels from tracks = truth: {100 * agree.mean():.2f} % of {int(ns.sum())} non-straight")
    confusion = pd.crosstab(r["true_label"], r["label"], rownames=["truth"], colnames=["track"])
    print(confusion.to_string())
    print(
        f"uncertain labels: {int(r['label_uncertain'].sum())}; wrong ones among them: "
        f"{int((~agree & r['label_uncertain'][ns]).sum())} of {int((~agree).sum())}"
    )
    if "converged" in r:
        ok = r["converged"].to_numpy(bool)
        norm_err = np.abs(r["m0_norm_Am2"] / r["true_norm"] - 1)[ok]
        elev_err = np.abs(r["m0_elevation_deg"] - r["true_elevation"])[ok]
        v0_err = np.abs(r["v0_um_s"] / r["true_v0"] - 1)[ok]
        pred = (r["predicted_label"] == r["true_label"])[ns]
        print(
            pd.crosstab(
                r["true_label"], r["predicted_label"], rownames=["truth"], colnames=["predicted"]
            ).to_string()
        )
        print(
            f"--infer over {args.fit_window_s:g} s: converged (rms <= 1.5 x noise) "
            f"{100 * ok.mean():.1f} % of {len(r)}"
        )
        print(
            f"  on converged: median |d norm|/norm {100 * np.median(norm_err):.2f} %, "
            f"median |d elevation| {np.median(elev_err):.2f} deg, "
            f"median |d v0|/v0 {100 * np.median(v0_err):.2f} %"
        )
        print(
            f"  predicted label = truth: {100 * pred.mean():.2f} % of {int(ns.sum())} non-straight"
        )
        per_f = r.groupby("frequency_hz")["converged"].mean().mul(100).round(1)
        print(
            "  converged % per frequency: " + ", ".join(f"{k:g} Hz {v}" for k, v in per_f.items())
        )
    t = r["time_s"].to_numpy()
    print(
        f"time per particle: median {np.median(t):.3f} s, 90th percentile "
        f"{np.percentile(t, 90):.3f} s, max {t.max():.3f} s, mean {t.mean():.3f} s"
    )
    c = r["cpu_time_s"].to_numpy()
    print(
        f"CPU time per particle: median {np.median(c):.3f} s, mean {c.mean():.3f} s "
        "(wall and CPU differ when other processes share the cores)"
    )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory {peak:.0f} MB")


if __name__ == "__main__":
    main()
