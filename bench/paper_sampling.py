"""Which sampling of the initial conditions can reach which of the paper's Fig. 4 statements,
anywhere in the mobility box of ``mqr-discover calibrate``.

Usage::

    .venv/bin/python bench/paper_sampling.py [--levels 3] [--n-per-frequency 1000] [--seed 21]
    .venv/bin/python bench/paper_sampling.py --points runs/cal/calibration.json \
        --orientation angles --n-per-frequency 5000

For every sampling (the moment's direction ``sphere`` | ``angles`` × its magnitude uniform |
log-uniform; ``--orientation`` and ``--magnitude`` keep some) and every mobility triple of a log
grid over the calibration box (``--levels`` values of each of μ_r, μ_⊥, μ_t between the box's
bounds) — or, with ``--points``, every triple of a calibration's 95 % confidence set (the
evaluated points that fit the target as well as its best) — one campaign of the paper's
frequencies is simulated and compared with the paper (:func:`mqr_discover.anomaly.compare`).
Printed per sampling: how many triples reach each statement (status agrees or close), the
triples that reach the most, and for the moment-range statement the largest upper end of the
central 90 % of anomalous |m0| found (counts and rates), against the paper's 30 pA m² and the
factor-2 tolerance. A line per triple goes to ``--out`` (CSV) if given.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mqr_discover.anomaly import compare, load_paper_reported
from mqr_discover.anomaly._settings import TOLERANCES
from mqr_discover.calibration import MOBILITY_BOUNDS
from mqr_discover.calibration._target import read_target
from reference_model import (
    CampaignDesign,
    RollerParameters,
    SimulationSettings,
    rollers_frame,
    simulate,
    stable_settings,
)

SAMPLINGS = [(o, log) for o in ("sphere", "angles") for log in (False, True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, default=3, help="grid values per mobility")
    parser.add_argument("--n-per-frequency", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--out", type=Path, help="CSV of every (sampling, triple)")
    parser.add_argument("--points", type=Path, help="calibration.json: its confidence set")
    parser.add_argument("--orientation", choices=("sphere", "angles"), action="append")
    parser.add_argument("--magnitude", choices=("uniform", "log"), action="append")
    args = parser.parse_args()
    paper = load_paper_reported()
    freqs = read_target("paper").frequencies_hz
    grid = np.geomspace(*MOBILITY_BOUNDS, args.levels)
    if args.points is None:
        triples = list(itertools.product(grid, repeat=3))
        where = "mobilities " + ", ".join(f"{g:.3g}" for g in grid)
    else:
        points = json.loads(args.points.read_text())["confidence_set"]["points"]
        triples = [(p["mu_r"], p["mu_perp"], p["mu_t"]) for p in points]
        where = f"the {len(triples)} points of the confidence set of {args.points}"
    samplings = [
        (o, log)
        for o, log in SAMPLINGS
        if (args.orientation is None or o in args.orientation)
        and (args.magnitude is None or ("log" if log else "uniform") in args.magnitude)
    ]
    rows = []
    t0 = time.perf_counter()
    for (orientation, log), (mu_r, mu_perp, mu_t) in itertools.product(samplings, triples):
        design = CampaignDesign(
            frequencies_hz=freqs,
            n_per_frequency=args.n_per_frequency,
            orientation=orientation,
            log_uniform_moment=log,
        )
        params = RollerParameters(mu_r=mu_r, mu_perp=mu_perp, mu_t=mu_t)
        initial = design.sample(args.seed)
        settings = stable_settings(initial, params, SimulationSettings())
        rollers = rollers_frame(simulate(initial, params, settings, n_threads=1))
        c = compare(rollers, paper=paper, tolerances=TOLERANCES)
        m = c["moment"].numbers
        rows.append(
            {
                "orientation": orientation,
                "log_uniform_moment": log,
                "mu_r": mu_r,
                "mu_perp": mu_perp,
                "mu_t": mu_t,
                "overall_pct": c["overall"].numbers["pct"],
                "peak_hz": c["peak"].numbers["counts"]["peak_hz"],
                "peak_pct": c["peak"].numbers["counts"]["pct"],
                "fewest_pct": c["all_frequencies"].numbers["fewest_pct"],
                "polar_over_equator": c["elevation"].numbers["counts"]["polar_over_equator"],
                "moment_high_counts": m["counts"]["high_pAm2"],
                "moment_high_rates": m["rates"]["high_pAm2"],
                **{f"status_{s.key}": s.status for s in c.statements},
            }
        )
    table = pd.DataFrame(rows)
    if args.out is not None:
        table.to_csv(args.out, index=False)
    keys = [s.key for s in c.statements if s.status != "no-statement"]
    print(
        f"{len(table)} campaigns of {len(freqs)} x {args.n_per_frequency} rollers in "
        f"{time.perf_counter() - t0:.0f} s; {where}"
    )
    hi, factor = paper.moment_range_pAm2[1], TOLERANCES.moment_factor
    for (orientation, log), part in table.groupby(["orientation", "log_uniform_moment"]):
        reach = ", ".join(
            f"{k} {int(part[f'status_{k}'].isin(['agrees', 'close']).sum())}" for k in keys
        )
        print(
            f"{orientation}, |m0| {'log-uniform' if log else 'uniform'}: triples reaching "
            f"each statement (of {len(part)}): {reach}"
        )
        reached = sum(part[f"status_{k}"].isin(["agrees", "close"]) for k in keys)
        agreed = sum(part[f"status_{k}"] == "agrees" for k in keys)
        # among equals, nearest the paper's overall and peak fractions (binomial z, squared)
        n = len(freqs) * args.n_per_frequency
        p0 = paper.n_anomalous / paper.n_simulated
        q0 = paper.peak_n_anomalous / paper.peak_n_simulated
        z2 = ((part["overall_pct"] / 100 - p0) ** 2 / (p0 * (1 - p0) / n)) + (
            (part["peak_pct"] / 100 - q0) ** 2 / (q0 * (1 - q0) / args.n_per_frequency)
        )
        best = part.assign(reached=reached, agreed=agreed, z2=z2).sort_values(
            ["reached", "agreed", "z2"], ascending=[False, False, True]
        )
        for _, b in best.head(3).iterrows():
            missing = [k for k in keys if b[f"status_{k}"] not in ("agrees", "close")]
            print(
                f"  reaches {b['reached']} of {len(keys)} ({b['agreed']} agree): μ_r "
                f"{b['mu_r']:.4g}, μ_⊥ {b['mu_perp']:.4g}, μ_t {b['mu_t']:.4g}: overall "
                f"{b['overall_pct']:.2f} %, peak {b['peak_hz']:g} Hz {b['peak_pct']:.2f} %, "
                f"fewest {b['fewest_pct']:.3f} %, polar/equator counts "
                f"{b['polar_over_equator']:.2f}; not reached: {', '.join(missing) or '-'}"
            )
        for reading in ("counts", "rates"):
            col = part[f"moment_high_{reading}"]
            best = part.loc[col.idxmax()]
            print(
                f"  |m0| upper end ({reading}): at most {col.max():.1f} pA m² (μ_r "
                f"{best['mu_r']:.3g}, μ_⊥ {best['mu_perp']:.3g}, μ_t {best['mu_t']:.3g}; "
                f"overall {best['overall_pct']:.2f} %) against the paper's {hi:g} "
                f"(reached from {hi / factor:g})"
            )


if __name__ == "__main__":
    main()
