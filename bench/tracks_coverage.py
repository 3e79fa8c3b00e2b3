"""Coverage study of ``calibrate --tracks``: how often its 95 % intervals hold the truth.

    python bench/tracks_coverage.py                     # 20 seeds, 4 recordings x 5 rollers
    python bench/tracks_coverage.py --seeds 40 --n-per-frequency 8 --jsonl coverage.jsonl
    python bench/tracks_coverage.py --summarise coverage.jsonl    # the table of those seeds

Each seed is one synthetic experiment that no test uses: rollers of the paper campaign's
distribution at 1.0, 1.5, 2.0 and 2.5 Hz (11.2 mT) with unequal mobilities drawn per seed
(μ_⊥/μ_r log-uniform in [1.5, 4], μ̃_t/μ_r uniform in [0.5, 0.9], μ_r = 5e13), integrated by
**the paper's rotate–project scheme** at <= 0.1 ms (the fits use RK4), recorded at 30 frames/s
for ``--duration-s`` with 0.4 µm Gaussian localisation noise in 2 µm pixels, image rows
pointing down and a random field phase at frame 0 per recording; 40 % of the rollers blink
out for 1–3 frames. Then the documented flow from the default (equal) mobilities, orientation
and phase unknown:

1. ``tracks --infer --y-axis auto --field-phase-deg auto`` on each recording (with
   ``--starts 64`` and two rounds of starts by default, to keep 20 seeds within an hour on two
   cores: ``calibrate --tracks`` fits again every particle these leave unconverged);
2. ``calibrate --tracks`` on the four.

Counted per seed: whether each ratio's interval covers the truth, its error, and per particle
that informs the ratios whether the ‖m0‖ and elevation intervals (state ± 1.96 standard
errors, the shared unknowns' uncertainty included) cover the truth; and each recording's
phase error. Prints a table; ``--jsonl`` appends one line per seed.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mqr_discover.tracks import (
    InferSettings,
    TracksCalibrationSettings,
    TracksSettings,
    analyze_tracks,
    calibrate_from_tracks,
    simulate_tracks,
)
from reference_model import CampaignDesign, RollerParameters

FREQUENCIES = (1.0, 1.5, 2.0, 2.5)
DT, PIXEL_UM, NOISE_UM = 1.0 / 30.0, 2.0, 0.4
Z95 = 1.959964


def blink(table: pd.DataFrame, rng: np.random.Generator) -> pd.DataFrame:
    """40 % of the particles lose a run of 1-3 frames inside their track."""
    drop = []
    for _, g in table.groupby("particle"):
        if rng.random() < 0.4:
            start = int(rng.integers(5, len(g) - 8))
            drop.extend(g.index[start : start + int(rng.integers(1, 4))])
    return table.drop(index=drop)


def one_seed(
    seed: int, n_per: int, duration_s: float, root: Path, fit: InferSettings, reuse: bool = False
) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    r_perp = float(np.exp(rng.uniform(np.log(1.5), np.log(4.0))))
    r_t = float(rng.uniform(0.5, 0.9))
    truth = RollerParameters(mu_r=5e13, mu_perp=r_perp * 5e13, mu_t=r_t * 5e13)
    initial = CampaignDesign(frequencies_hz=FREQUENCIES, n_per_frequency=n_per).sample(seed + 7)
    n_frames = round(duration_s / DT) + 1
    dirs, true_phase, truth_rows = [], {}, []
    t0 = time.perf_counter()
    for k, f in enumerate(FREQUENCIES):
        sel = initial.take(np.flatnonzero(initial.frequency_hz == f))
        phase = float(rng.uniform(0.0, 360.0))
        table = simulate_tracks(
            sel,
            frame_interval_s=DT,
            n_frames=n_frames,
            noise_um=NOISE_UM,
            pixel_size_um=PIXEL_UM,
            params=truth,
            seed=seed * 10 + k,
            scheme="paper",
            field_phase_deg=phase,
            y_axis="down",
        )
        table = blink(table, rng)
        settings = TracksSettings(
            DT,
            PIXEL_UM,
            f,
            infer=True,
            n_bootstrap=0,
            y_axis="auto",
            field_phase_deg="auto",
            seed=seed,
            orientation_particles=n_per,
            fit=fit,
        )
        # the step's settings in the name, so that a reused output is one made with them
        out = root / f"seed{seed}-n{n_per}-{duration_s:g}s-{fit.n_starts}x{fit.max_rounds}-{f:g}Hz"
        if not (reuse and (out / "manifest.json").is_file()):
            analyze_tracks(table, settings).save(out, force=True)
        dirs.append(out)
        true_phase[str(out)] = phase
        m = sel.m0_Am2
        norm = np.linalg.norm(m, axis=1)
        truth_rows.append(
            pd.DataFrame(
                {
                    "recording": k,
                    "particle": sel.roller_id,
                    "true_norm": norm,
                    "true_elevation": np.degrees(np.arcsin(m[:, 2] / norm)),
                }
            )
        )
    t_tracks = time.perf_counter() - t0
    t1 = time.perf_counter()
    cal = calibrate_from_tracks(dirs, TracksCalibrationSettings(seed=seed))
    t_cal = time.perf_counter() - t1
    true = {"mu_perp/mu_r": r_perp, "mu_t/mu_r": r_t}
    ratios = {
        r.name: {
            "truth": true[r.name],
            "value": r.value,
            "interval": [r.low, r.high],
            "profile_interval": [r.profile_low, r.profile_high],
            "covers": bool(r.low <= true[r.name] <= r.high),
            "profile_covers": bool(r.profile_low <= true[r.name] <= r.profile_high),
            "error": r.value / true[r.name] - 1.0,
        }
        for r in cal.ratios
    }
    phase_flip = {}
    phase_err = []
    for ph in cal.phases:
        d = (ph["phase_deg"] - true_phase[ph["path"]]) % 360.0
        phase_flip[ph["path"]] = abs(d - 180.0) < 90.0
        phase_err.append(float(min(d % 180.0, 180.0 - d % 180.0)))
    truth_table = pd.concat(truth_rows).set_index(["recording", "particle"])
    norm_cover, elev_cover, norm_err, elev_err = [], [], [], []
    for p in cal.particles:
        if not p.informs or not p.state:
            continue
        t = truth_table.loc[(p.recording, p.particle)]
        flip = phase_flip[cal.sources[p.recording]]
        elev_true = -t["true_elevation"] if flip else t["true_elevation"]
        s = p.state
        norm_cover.append(abs(s["m0_norm_Am2"] - t["true_norm"]) <= Z95 * s["m0_norm_err_Am2"])
        elev_cover.append(abs(s["m0_elevation_deg"] - elev_true) <= Z95 * s["m0_elevation_err_deg"])
        norm_err.append(abs(s["m0_norm_Am2"] / t["true_norm"] - 1.0))
        elev_err.append(abs(s["m0_elevation_deg"] - elev_true))
    return {
        "seed": seed,
        "ratios": ratios,
        "n_particles": cal.n_particles,
        "n_informing": cal.n_inliers,
        "chi2_per_dof": cal.chi2_per_dof,
        "phase_error_deg": phase_err,
        "norm_coverage": float(np.mean(norm_cover)) if norm_cover else float("nan"),
        "elevation_coverage": float(np.mean(elev_cover)) if elev_cover else float("nan"),
        "norm_median_error": float(np.median(norm_err)) if norm_err else float("nan"),
        "elevation_median_error_deg": float(np.median(elev_err)) if elev_err else float("nan"),
        "n_states": len(norm_cover),
        "tracks_s": t_tracks,
        "calibrate_s": t_cal,
        "warnings": cal.warnings,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=9100)
    parser.add_argument("--n-per-frequency", type=int, default=5)
    parser.add_argument("--duration-s", type=float, default=3.0)
    parser.add_argument(
        "--starts", type=int, default=64, help="tracks --starts of step 1 (its default: 256)"
    )
    parser.add_argument("--max-rounds", type=int, default=2, help="rounds of starts of step 1")
    parser.add_argument("--jsonl", help="append one JSON line per seed to this file")
    parser.add_argument(
        "--work-dir",
        help="keep step 1's tracks outputs here and reuse those already there (to rerun step 2 "
        "alone after a change of calibrate; delete the directory when step 1 changes)",
    )
    parser.add_argument(
        "--summarise", metavar="JSONL", help="only print the table of the seeds in this file"
    )
    args = parser.parse_args()
    if args.summarise:
        with open(args.summarise, encoding="utf-8") as fh:
            summarise([json.loads(line) for line in fh if line.strip()])
        return
    if args.work_dir:
        root = Path(args.work_dir)
        root.mkdir(parents=True, exist_ok=True)
    else:
        root = Path(tempfile.mkdtemp(prefix="tracks-coverage-"))
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        fit = InferSettings(n_starts=args.starts, max_rounds=args.max_rounds)
        row = one_seed(seed, args.n_per_frequency, args.duration_s, root, fit, bool(args.work_dir))
        rows.append(row)
        if args.jsonl:
            with open(args.jsonl, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
        rp, rt = row["ratios"]["mu_perp/mu_r"], row["ratios"]["mu_t/mu_r"]  # type: ignore[index]
        print(
            f"seed {seed}: mu_perp/mu_r {rp['value']:.4g} (truth {rp['truth']:.4g}, "
            f"covers {rp['covers']}), mu_t/mu_r {rt['value']:.4g} (truth {rt['truth']:.4g}, "
            f"covers {rt['covers']}); {row['n_informing']}/{row['n_particles']} informing; "
            f"|m0| covered {row['norm_coverage']:.2f}, elevation {row['elevation_coverage']:.2f}; "
            f"{row['tracks_s']:.0f} + {row['calibrate_s']:.0f} s",
            flush=True,
        )
    summarise(rows)


def summarise(rows: list[dict[str, object]]) -> None:
    """The table of the closing note: coverage and errors over the seeds."""
    n = len(rows)
    print(f"\n{n} seeds (paper's integrator for the truth, RK4 in the fits)")
    for name in ("mu_perp/mu_r", "mu_t/mu_r"):
        r = [row["ratios"][name] for row in rows]  # type: ignore[index]
        covers = sum(x["covers"] for x in r)
        profile = sum(x["profile_covers"] for x in r)
        err = np.abs([x["error"] for x in r])
        half = [50.0 * (x["interval"][1] - x["interval"][0]) / x["value"] for x in r]
        print(
            f"  {name}: interval covers the truth in {covers}/{n} ({100 * covers / n:.0f} %; "
            f"profile alone {profile}/{n}); |error| median {100 * np.median(err):.2f} %, "
            f"max {100 * err.max():.2f} %; half-width median {np.median(half):.2g} %, "
            f"max {np.max(half):.3g} %"
        )
    missed = [row for row in rows if not all(x["covers"] for x in row["ratios"].values())]  # type: ignore[attr-defined]
    warned = [row for row in missed if row["warnings"]]
    quiet = [row for row in rows if not row["warnings"]]
    quiet_cover = sum(all(x["covers"] for x in row["ratios"].values()) for row in quiet)  # type: ignore[attr-defined]
    print(
        f"  seeds with a ratio missed: {len(missed)}, of which warned {len(warned)}; seeds "
        f"without a warning: {len(quiet)}, both ratios covered in {quiet_cover}"
    )
    states = np.array([row["n_states"] for row in rows], dtype=float)
    for key, what in (("norm_coverage", "|m0|"), ("elevation_coverage", "elevation")):
        cov = np.array([row[key] for row in rows], dtype=float)
        ok = np.isfinite(cov)
        print(
            f"  per-particle {what} intervals cover the truth "
            f"{100 * np.sum(cov[ok] * states[ok]) / np.sum(states[ok]):.1f} % of "
            f"{int(np.sum(states[ok]))} particles"
        )
    print(
        f"  median |m0| error {100 * np.median([r['norm_median_error'] for r in rows]):.2f} %, "
        f"elevation {np.median([r['elevation_median_error_deg'] for r in rows]):.2f} deg; "
        f"phase error median {np.median([e for r in rows for e in r['phase_error_deg']]):.3g} deg"  # type: ignore[attr-defined]
    )
    print(
        f"  time per seed: tracks {np.median([r['tracks_s'] for r in rows]):.0f} s, calibrate "
        f"{np.median([r['calibrate_s'] for r in rows]):.0f} s (medians)"
    )


if __name__ == "__main__":
    main()
