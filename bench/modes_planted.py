"""How often the mode rule names planted trajectories right, per kind and frequency, through
the streamed-feature arithmetic (velocities every 10 ms with white noise) and through
``tracks`` (positions at 25 frames/s with tracking noise).

    python bench/modes_planted.py [--copies 50] [--velocity-noise 0.05] [--position-noise 0.3]
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from mqr_discover import TracksSettings, analyze_tracks
from mqr_discover.modes import PLANTED_MODES, planted_path
from reference_model import (
    MODE_NAMES,
    classify,
    classify_modes,
    mean_turning_angle,
    series_features,
)

FREQUENCIES = (0.46, 1.0, 2.0)


def _streamed(velocity: np.ndarray, f: float) -> str:
    n = len(velocity) - 1
    feat = series_features(velocity, 0.01, f, speed_unit_per_um_s=1.0)
    theta = mean_turning_angle(velocity)
    code = classify_modes(feat[None], [theta], [classify(theta)], [f], n * 0.01, n)
    return MODE_NAMES[int(code[0])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=50)
    parser.add_argument("--velocity-noise", type=float, default=0.05, help="[µm/s]")
    parser.add_argument("--position-noise", type=float, default=0.3, help="[µm]")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    t_fine, t_frames = np.arange(1001) * 0.01, np.arange(251) * 0.04
    print(
        f"{args.copies} copies per kind and frequency; streamed: white velocity noise "
        f"{args.velocity_noise:g} µm/s every 10 ms; tracks: {args.position_noise:g} µm at 25 "
        "frames/s"
    )
    print("| f [Hz] | kind | mode | streamed right [%] | tracks right [%] |")
    print("|---|---|---|---|---|")
    totals = {"streamed": [0, 0], "tracks": [0, 0]}
    for f in FREQUENCIES:
        tables, want, right = [], [], {}
        for kind, mode in PLANTED_MODES.items():
            ok = 0
            for _ in range(args.copies):
                _, vel = planted_path(kind, t_fine, f, rng)
                ok += _streamed(vel + rng.normal(0, args.velocity_noise, vel.shape), f) == mode
                pos, _ = planted_path(kind, t_frames, f, rng)
                xy = pos + rng.normal(0, args.position_noise, pos.shape)
                tables.append(
                    pd.DataFrame(
                        {
                            "frame": np.arange(len(t_frames)),
                            "particle": len(want),
                            "x": xy[:, 0],
                            "y": xy[:, 1],
                        }
                    )
                )
                want.append(mode)
            right[kind] = ok
        res = analyze_tracks(pd.concat(tables), TracksSettings(0.04, 1.0, f, n_bootstrap=0))
        got = res.table.set_index("particle").loc[np.arange(len(want)), "mode"].to_numpy()
        hits = got == np.asarray(want)
        for i, (kind, mode) in enumerate(PLANTED_MODES.items()):
            tracked = int(hits[i * args.copies : (i + 1) * args.copies].sum())
            print(
                f"| {f:g} | {kind} | {mode} | {100 * right[kind] / args.copies:.0f} | "
                f"{100 * tracked / args.copies:.0f} |"
            )
            totals["streamed"][0] += right[kind]
            totals["tracks"][0] += tracked
            totals["streamed"][1] += args.copies
            totals["tracks"][1] += args.copies
    for name, (k, n) in totals.items():
        print(f"{name}: {k} of {n} right ({100 * k / n:.1f} %)")


if __name__ == "__main__":
    main()
