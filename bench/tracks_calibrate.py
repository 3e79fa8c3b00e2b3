"""``calibrate --tracks`` on tracks of rollers with unequal mobilities, against the truth.

    python bench/tracks_calibrate.py                      # 180 rollers, 6 frequencies x 30
    python bench/tracks_calibrate.py --n-per-frequency 5 --frequencies 1.5,2   # a quick look

Rollers of the paper campaign's distribution (seed 424242 by default, used by no test) are
simulated with μ_⊥/μ_r = 1.6 and μ̃_t/μ_r = 0.7 (μ_r = 5e13) for ``--duration-s`` and written as
trackpy tables, one per frequency (25 frames/s, 0.65 µm pixels, 0.3 µm noise). Then, as an
experimenter would:

1. ``tracks --infer`` on each table with the default (equal) mobilities;
2. ``calibrate --tracks`` on all the directories (timed: the number the target is about);
3. ``tracks --infer --parameters calibration.json`` on each table again.

Prints the ratios against the truth with their intervals, the converged fraction and the
predicted-label agreement (against the labels the true model gives) before and after.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mqr_discover._inputs import read_parameters
from mqr_discover.tracks import (
    TracksCalibrationSettings,
    TracksSettings,
    analyze_tracks,
    calibrate_from_tracks,
    simulate_tracks,
)
from reference_model import CampaignDesign, RollerParameters, simulate

TRUTH = RollerParameters(mu_r=5e13, mu_perp=8e13, mu_t=3.5e13)


def _run_tracks(tables, params, out_root: Path, tag: str, dt: float, px: float, force=False):  # type: ignore[no-untyped-def]
    dirs, parts = [], []
    start = time.perf_counter()
    for f, table in tables.items():
        settings = TracksSettings(dt, px, f, infer=True, n_bootstrap=0)
        result = analyze_tracks(table, settings, params)
        out = out_root / f"{tag}-{f:g}"
        result.save(out, force=force)
        dirs.append(out)
        parts.append(result.table)
    return dirs, pd.concat(parts).set_index("particle"), time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-per-frequency", type=int, default=30)
    parser.add_argument("--frequencies", default="0.46,0.86,1.0,1.5,2.0,2.5")
    parser.add_argument("--duration-s", type=float, default=10.0)
    parser.add_argument("--noise-um", type=float, default=0.3)
    parser.add_argument("--seed", type=int, default=424242)
    parser.add_argument("--out", help="keep the directories here (default: a temporary one)")
    parser.add_argument(
        "--n-windows",
        type=int,
        default=TracksCalibrationSettings().n_windows,
        help="continuation windows of calibrate --tracks, doubling up to --window-fraction",
    )
    parser.add_argument(
        "--window-fraction",
        type=float,
        default=TracksCalibrationSettings().window_fraction,
        help="fraction of the tracks' fitting window that calibrate --tracks fits",
    )
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="reuse the tracks --infer outputs (default-*) already in --out (same arguments)",
    )
    args = parser.parse_args()
    frequencies = tuple(float(f) for f in args.frequencies.split(","))
    dt, px = 0.04, 0.65
    n_frames = round(args.duration_s / dt) + 1
    initial = CampaignDesign(
        frequencies_hz=frequencies, n_per_frequency=args.n_per_frequency
    ).sample(args.seed)
    truth = pd.Series(simulate(initial, TRUTH).label_names, index=initial.roller_id)
    tables = {}
    for f in frequencies:
        sel = initial.take(np.flatnonzero(initial.frequency_hz == f))
        tables[f] = simulate_tracks(
            sel,
            frame_interval_s=dt,
            n_frames=n_frames,
            noise_um=args.noise_um,
            pixel_size_um=px,
            params=TRUTH,
            seed=args.seed + int(100 * f),
        )
    root = Path(args.out or tempfile.mkdtemp(prefix="tracks-calibrate-"))
    root.mkdir(parents=True, exist_ok=True)
    if args.reuse:
        dirs = [root / f"default-{f:g}" for f in frequencies]
        before = pd.concat(pd.read_parquet(d / "tracks.parquet") for d in dirs).set_index(
            "particle"
        )
        t_before = float("nan")
    else:
        dirs, before, t_before = _run_tracks(tables, RollerParameters(), root, "default", dt, px)
    print(
        f"{len(initial)} rollers ({args.n_per_frequency} x {len(frequencies)} frequencies), "
        f"truth mu_perp/mu_r {TRUTH.mu_perp / TRUTH.mu_r:g}, mu_t/mu_r {TRUTH.mu_t / TRUTH.mu_r:g}"
    )
    report("default mobilities", before, truth, t_before)
    start = time.perf_counter()
    cal = calibrate_from_tracks(
        [str(d) for d in dirs],
        TracksCalibrationSettings(
            seed=args.seed, window_fraction=args.window_fraction, n_windows=args.n_windows
        ),
        progress=lambda m: print("   ", m, flush=True),
    )
    t_cal = time.perf_counter() - start
    cal_dir = root / f"calibration-{args.window_fraction:g}"
    cal.save(cal_dir, force=args.reuse)
    print(cal.summary())
    print(f"calibrate --tracks: {t_cal:.1f} s wall for {cal.n_particles} particles")
    true_ratio = {"mu_perp/mu_r": TRUTH.mu_perp / TRUTH.mu_r, "mu_t/mu_r": TRUTH.mu_t / TRUTH.mu_r}
    for r in cal.ratios:
        err = r.value / true_ratio[r.name] - 1
        print(
            f"  {r.name}: {r.value:.4g} vs truth {true_ratio[r.name]:.4g} ({100 * err:+.2f} %), "
            f"interval [{r.low:.4g}, {r.high:.4g}] covers truth: {r.low <= true_ratio[r.name] <= r.high}"
        )
    params = read_parameters(cal_dir / "calibration.json")
    _, after, t_after = _run_tracks(tables, params, root, "calibrated", dt, px, force=args.reuse)
    report("calibrated mobilities", after, truth, t_after)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak memory {peak:.0f} MB; outputs in {root}")
    print(json.dumps({"ratios": {r.name: r.value for r in cal.ratios}, "calibrate_s": t_cal}))


def report(what: str, table: pd.DataFrame, truth: pd.Series, seconds: float) -> None:
    t = table.join(truth.rename("true_label"))
    ok = t["converged"].to_numpy(bool)
    pred = (t["predicted_label"] == t["true_label"]).to_numpy(bool)
    print(
        f"tracks --infer with {what}: converged {100 * ok.mean():.1f} % of {len(t)}; predicted "
        f"label = truth {100 * pred.mean():.2f} %; measured label = truth "
        f"{100 * (t['label'] == t['true_label']).mean():.2f} % ({seconds:.0f} s)"
    )


if __name__ == "__main__":
    main()
