"""Coverage of the mean turning angle's interval of ``tracks``: how often θ̄'s 95 % interval
holds the θ̄ of the true motion over the same frames.

    python bench/tracks_turning_coverage.py                  # 20 seeds x 4 frequencies x 10
    python bench/tracks_turning_coverage.py --seeds 40 --noise-um 0.3 --frames 250

Each seed: rollers of the paper campaign's distribution at 1.0, 1.5, 2.0 and 2.5 Hz (11.2 mT)
with unequal mobilities (μ_⊥/μ_r = 2.7, μ̃_t/μ_r = 0.625), integrated by the paper's
rotate–project scheme (≤ 0.1 ms), recorded at 30 frames/s with Gaussian localisation noise in
2 µm pixels, 40 % of the rollers blinking out for 1-3 frames. ``tracks`` labels them (no
inference: θ̄ and its interval come from the track alone). The truth is θ̄ of the true
velocities at the same frames (the simulator's own convention, per 10 ms), from a second
integration of each roller by the same scheme at the same step, so that the comparison
isolates the estimator. Prints the coverage overall and per label, the median error and the
median interval width. With a smaller ``--noise-um`` the coverage falls: the bias of the
Savitzky–Golay end velocities that the interval's second estimator leaves (a turn that is not
uniform over its shortest window) does not shrink with the noise.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd
from tracks_coverage import DT, FREQUENCIES, PIXEL_UM, blink  # the coverage study's recordings

from mqr_discover.tracks import TracksSettings, analyze_tracks, simulate_tracks
from mqr_discover.tracks._label import normalised_turning
from reference_model import (
    CampaignDesign,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)

TRUTH = RollerParameters(mu_r=5e13, mu_perp=2.7 * 5e13, mu_t=0.625 * 5e13)


def one_seed(seed: int, n_per: int, n_frames: int, noise_um: float) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    initial = CampaignDesign(frequencies_hz=FREQUENCIES, n_per_frequency=n_per).sample(seed)
    rows = []
    for k, f in enumerate(FREQUENCIES):
        sel = initial.take(np.flatnonzero(initial.frequency_hz == f))
        phase = float(rng.uniform(0.0, 360.0))
        table = simulate_tracks(
            sel,
            frame_interval_s=DT,
            n_frames=n_frames,
            noise_um=noise_um,
            pixel_size_um=PIXEL_UM,
            params=TRUTH,
            seed=seed * 10 + k,
            scheme="paper",
            field_phase_deg=phase,
            y_axis="down",
        )
        table = blink(table, rng)
        settings = TracksSettings(
            DT, PIXEL_UM, f, y_axis="down", field_phase_deg=phase, seed=seed, n_bootstrap=200
        )
        result = analyze_tracks(table, settings).table.set_index("particle")
        true = simulate_trajectories(
            sel,
            TRUTH,
            SimulationSettings(
                scheme="paper", dt_s=DT / 334, duration_s=(n_frames - 1) * DT, sample_interval_s=DT
            ),
        )
        theta = normalised_turning(true.data[:, :, 2:4], DT)
        for rid, th in zip(true.roller_id.tolist(), theta.tolist(), strict=True):
            if rid not in result.index:
                continue
            r = result.loc[rid]
            rows.append(
                {
                    "seed": seed,
                    "frequency_hz": f,
                    "particle": rid,
                    "true_deg": th,
                    "theta_deg": r["mean_turning_deg"],
                    "low": r["mean_turning_low_deg"],
                    "high": r["mean_turning_high_deg"],
                    "label": r["label"],
                }
            )
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=5100)
    parser.add_argument("--n-per-frequency", type=int, default=10)
    parser.add_argument("--frames", type=int, default=91)
    parser.add_argument("--noise-um", type=float, default=0.4)
    args = parser.parse_args()
    frames = [
        one_seed(s, args.n_per_frequency, args.frames, args.noise_um)
        for s in range(args.first_seed, args.first_seed + args.seeds)
    ]
    t = pd.concat(frames)
    t["covers"] = (t["low"] <= t["true_deg"]) & (t["true_deg"] <= t["high"])
    per_seed = t.groupby("seed")["covers"].mean()
    print(
        f"{len(t)} particles, {args.seeds} seeds, {args.frames} frames at {1 / DT:g} fps, "
        f"{args.noise_um:g} um noise: theta interval covers the truth {100 * t.covers.mean():.1f} % "
        f"(per seed: median {100 * per_seed.median():.0f} %, lowest {100 * per_seed.min():.0f} %); "
        f"median width {np.median(t.high - t.low):.3g} deg"
    )
    for label, g in t.groupby("label"):
        err = g.theta_deg - g.true_deg
        print(
            f"  {label}: {len(g)} particles, covers {100 * g.covers.mean():.1f} %, "
            f"median error {np.median(err):+.2g} deg, median |error| {np.median(np.abs(err)):.2g}, "
            f"median width {np.median(g.high - g.low):.2g} deg"
        )


if __name__ == "__main__":
    main()
