"""``fit-sindy --tracks`` against tracks from an independent integrator: detection of an added
alignment term, false terms, ratio errors, χ²/dof and wall time.

    python bench/law_detection.py                         # the table of docs/law.md
    python bench/law_detection.py --seeds 1 --sizes 0,0.01 --fps 50 --noise-um 0.1   # a look
    python bench/law_detection.py --seeds 10 --first-seed 10 --jsonl runs.jsonl  # seeds 10-19
    python bench/law_detection.py --summarise runs.jsonl more.jsonl             # their table

Per seed and setting, rollers of the paper campaign's distribution (seed 20261222 + seed, used
by no test), spread over ``--frequencies``, are integrated by SciPy's ``solve_ivp`` (DOP853,
rtol 1e-10, not the project's kernel) under the paper's law with μ_⊥/μ_r = ``--mu-perp-ratio``
and μ̃_t/μ_r = ``--mu-t-ratio`` (μ_r = 5e13) plus ``size`` × (m × B) × m [1/(s pA m² mT)],
written as trackpy tables with Gaussian noise, then, as an experimenter would, ``tracks --infer``
at the default (equal) mobilities on each table and ``fit_moment_law`` on the directories
(timed: wall and this process's CPU time, which a loaded machine tells apart). Prints one row
per (size, noise, fps) over the seeds: selected = truth and false-term counts, the largest ratio
errors and whether their 95 % intervals cover the truth, the median χ²/dof of the selected law,
how many seeds warned, median times. ``--jsonl`` keeps one line per seed, so that a study can be
run in pieces and ``--summarise`` prints the table of all of them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from mqr_discover.law import MomentLawSettings, fit_moment_law
from mqr_discover.tracks import TracksSettings, analyze_tracks
from reference_model import CampaignDesign, RollerParameters

MU_R = 5e13
#: SI -> scaled units (µm, s, pA m², mT).
MU_SCALE = 1e-15


def _rhs(t: float, s: np.ndarray, k: dict[str, float]) -> np.ndarray:
    """The continuous law in scaled units: state (x, y, m_x, m_y, m_z, u_x, u_y)."""
    _, _, mx, my, mz, ux, uy = s
    w = k["omega"] * t
    bx, by = k["b0"] * math.cos(w), -k["b0"] * math.sin(w)
    vx = k["v0"] * ux + k["g"] * mz * bx
    vy = k["v0"] * uy + k["g"] * mz * by
    tz = mx * by - my * bx
    ox = -k["c"] * vy - k["align"] * mz * by
    oy = k["c"] * vx + k["align"] * mz * bx
    oz = (k["spin"] + k["align"]) * tz
    uz = k["spin"] * tz
    return np.array(
        [vx, vy, oy * mz - oz * my, oz * mx - ox * mz, ox * my - oy * mx, -uz * uy, uz * ux]
    )


def simulate_table(
    initial: object,
    params: RollerParameters,
    align: float,
    fps: float,
    duration_s: float,
    noise_um: float,
    rng: np.random.Generator,
) -> dict[float, pd.DataFrame]:
    """trackpy tables (one per frequency) of rollers integrated by solve_ivp; y as image rows
    (down), the field along +x at frame 0 and every roller seen from frame 0."""
    dt = 1.0 / fps
    n = round(duration_s * fps) + 1
    t_eval = np.arange(n) * dt
    a_um = params.radius_m * 1e6
    rows: dict[float, list[pd.DataFrame]] = {}
    ic = initial  # InitialConditions
    for i in range(len(ic.frequency_hz)):  # type: ignore[attr-defined]
        f = float(ic.frequency_hz[i])  # type: ignore[attr-defined]
        m0 = np.asarray(ic.m0_Am2[i]) * 1e12  # type: ignore[attr-defined]
        psi = math.radians(float(ic.psi_deg[i]))  # type: ignore[attr-defined]
        k = {
            "omega": 2 * math.pi * f,
            "b0": float(ic.field_mT[i]),  # type: ignore[attr-defined]
            "v0": float(ic.v0_um_s[i]),  # type: ignore[attr-defined]
            "g": a_um * params.mu_t * MU_SCALE,
            "c": params.mu_r / (a_um * params.mu_t),
            "spin": params.mu_perp * MU_SCALE,
            "align": align,
        }
        s0 = np.array([0.0, 0.0, *m0, math.cos(psi), math.sin(psi)])
        sol = solve_ivp(
            _rhs,
            (0.0, t_eval[-1]),
            s0,
            method="DOP853",
            t_eval=t_eval,
            rtol=1e-10,
            atol=1e-10,
            args=(k,),
        )
        xy = sol.y[0:2].T + rng.uniform(0, 2000, 2) + noise_um * rng.standard_normal((n, 2))
        rows.setdefault(f, []).append(
            pd.DataFrame(
                {
                    "frame": np.arange(n),
                    "particle": int(ic.roller_id[i]),  # type: ignore[attr-defined]
                    "x": xy[:, 0],
                    "y": -xy[:, 1],
                }
            )
        )
    return {f: pd.concat(v, ignore_index=True) for f, v in rows.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first-seed .. + seeds - 1")
    parser.add_argument("--sizes", default="0,0.003,0.01", help="alignment coefficients")
    parser.add_argument("--noise-um", default="0.1,0.3")
    parser.add_argument("--fps", default="25,50")
    parser.add_argument("--frequencies", default="1,1.5,2")
    parser.add_argument("--n-per-frequency", type=int, default=12)
    parser.add_argument("--duration-s", type=float, default=4.0)
    parser.add_argument("--mu-perp-ratio", type=float, default=1.0)
    parser.add_argument("--mu-t-ratio", type=float, default=1.0)
    parser.add_argument("--out", help="keep the tracks directories here")
    parser.add_argument("--jsonl", type=Path, help="append one line per run (seed) here")
    parser.add_argument(
        "--summarise", nargs="+", type=Path, metavar="JSONL", help="only print the table of these"
    )
    args = parser.parse_args()
    if args.summarise:
        records = [
            json.loads(line) for path in args.summarise for line in path.read_text().splitlines()
        ]
        _table(records)
        return
    truth = RollerParameters(
        mu_r=MU_R, mu_perp=MU_R * args.mu_perp_ratio, mu_t=MU_R * args.mu_t_ratio
    )
    freqs = tuple(float(f) for f in args.frequencies.split(","))
    records = []
    with contextlib.ExitStack() as stack:  # without --out, the tracks go when the run ends
        root = Path(
            args.out or stack.enter_context(tempfile.TemporaryDirectory(prefix="law-detection-"))
        )
        for size in (float(s) for s in args.sizes.split(",")):
            for noise in (float(s) for s in args.noise_um.split(",")):
                for fps in (float(s) for s in args.fps.split(",")):
                    for seed in range(args.first_seed, args.first_seed + args.seeds):
                        records.append(_one(args, truth, freqs, size, noise, fps, seed, root))
                        print(json.dumps(records[-1]), flush=True)
                        if args.jsonl:
                            with args.jsonl.open("a") as fh:
                                fh.write(json.dumps(records[-1]) + "\n")
    _table(records)


def _one(args, truth, freqs, size, noise, fps, seed, root):  # type: ignore[no-untyped-def]
    """One seed of one setting: simulate, ``tracks --infer`` per table, the law; its record."""
    rng = np.random.default_rng(np.random.SeedSequence([20261222, seed, round(1e6 * size)]))
    initial = CampaignDesign(frequencies_hz=freqs, n_per_frequency=args.n_per_frequency).sample(
        20261222 + seed
    )
    tables = simulate_table(initial, truth, size, fps, args.duration_s, noise, rng)
    start, cpu = time.perf_counter(), time.process_time()
    dirs = []
    for f, table in tables.items():
        settings = TracksSettings(1.0 / fps, 1.0, f, infer=True, n_bootstrap=0, seed=seed)
        out = root / f"a{size:g}-n{noise:g}-fps{fps:g}-s{seed}-f{f:g}"
        analyze_tracks(table, settings, RollerParameters()).save(out, force=True)
        dirs.append(out)
    t_tracks = (time.perf_counter() - start, time.process_time() - cpu)
    start, cpu = time.perf_counter(), time.process_time()
    res = fit_moment_law(dirs, MomentLawSettings())
    t_law = (time.perf_counter() - start, time.process_time() - cpu)
    want = {"rolling", "spin"} | ({"alignment"} if size > 0 else set())
    ratios = {"mu_perp/mu_r": truth.mu_perp / MU_R, "mu_t/mu_r": truth.mu_t / MU_R}
    return {
        "size": size,
        "noise_um": noise,
        "fps": fps,
        "seed": seed,
        "rollers": args.n_per_frequency * len(freqs),
        "duration_s": args.duration_s,
        "truth": ratios,
        "selected": list(res.selected),
        "correct": set(res.selected) == want,
        "false": bool(set(res.selected) - want),
        "ratio_error": {k: res.ratios[k]["value"] / v - 1 for k, v in ratios.items()},
        "ratio_covers": {k: _covers(res.ratios[k]["interval"], v) for k, v in ratios.items()},
        "ratio_interval": {k: res.ratios[k]["interval"] for k in ratios},
        "alignment": res.terms["alignment"].coefficient,
        "alignment_interval": [res.terms["alignment"].low, res.terms["alignment"].high],
        "chi2_per_dof": res.chi2_per_dof["selected"]["chi2_per_dof"],
        "informing": res.n_informing,
        "warnings": list(res.warnings),
        "tracks_s": t_tracks[0],
        "tracks_cpu_s": t_tracks[1],
        "law_s": t_law[0],
        "law_cpu_s": t_law[1],
    }


def _covers(interval: list[float | None], value: float) -> bool:
    lo, hi = interval
    return lo is not None and hi is not None and bool(lo <= value <= hi)


def _table(records: list[dict[str, Any]]) -> None:
    """One row per (truth, rollers, size, noise, fps) over its seeds."""
    cells: dict[tuple[float, ...], list[dict[str, Any]]] = {}
    for r in records:
        key = (
            r["truth"]["mu_perp/mu_r"],
            r["truth"]["mu_t/mu_r"],
            r["rollers"],
            r["duration_s"],
            r["size"],
            r["noise_um"],
            r["fps"],
        )
        cells.setdefault(key, []).append(r)
    print(
        "| truth mu_perp/mu_r, mu_t/mu_r | rollers x s | alignment | noise µm | fps | seeds: "
        "selected = truth | false term | ratio error median (max) perp; t | ratio intervals "
        "cover (perp, t) | chi2/dof median (max) | warned | tracks s wall (CPU) | law s wall "
        "(CPU) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (rp, rt, n, dur, size, noise, fps), runs in sorted(cells.items()):
        k = len(runs)

        def err(name: str, runs: list[dict[str, Any]] = runs) -> str:
            e = np.abs([100 * r["ratio_error"][name] for r in runs])
            return f"{np.median(e):.2f} % ({e.max():.2f} %)"

        chi = [r["chi2_per_dof"] for r in runs]
        cover = [
            sum(r["ratio_covers"][name] for r in runs) for name in ("mu_perp/mu_r", "mu_t/mu_r")
        ]
        med = {
            q: float(np.median([r[q] for r in runs]))
            for q in ("tracks_s", "tracks_cpu_s", "law_s", "law_cpu_s")
        }
        print(
            f"| {rp:g}, {rt:g} | {n} x {dur:g} | {size:g} | {noise:g} | {fps:g} | "
            f"{sum(r['correct'] for r in runs)}/{k} | {sum(r['false'] for r in runs)}/{k} | "
            f"{err('mu_perp/mu_r')}; {err('mu_t/mu_r')} | {cover[0]}/{k}, {cover[1]}/{k} | "
            f"{np.median(chi):.3f} ({max(chi):.3f}) | {sum(bool(r['warnings']) for r in runs)}/{k} | "
            f"{med['tracks_s']:.0f} ({med['tracks_cpu_s']:.0f}) | {med['law_s']:.0f} "
            f"({med['law_cpu_s']:.0f}) |"
        )


if __name__ == "__main__":
    main()
