"""dt-convergence study: anomalous fraction per frequency against dt, for each scheme.

    python bench/convergence.py                      # rk4 on the paper campaign, paper on 1,000/f
    python bench/convergence.py --paper-n 200 --rk4-dts 0.01,0.005,0.001

The rk4 rows use the paper campaign (10 x 10,000 rollers, seed 0); the rotate-project rows the
first ``--paper-n`` rollers of each frequency (it is ~100x more expensive), compared with rk4 at
the finest dt on the same rollers. "flips" is the fraction of rollers whose label differs from
the reference.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from reference_model import CampaignDesign, InitialConditions, Label, SimulationSettings, simulate


def floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def fractions(
    initial: InitialConditions, scheme: str, dt: float
) -> tuple[pd.Series, np.ndarray, float]:
    settings = SimulationSettings(scheme=scheme, dt_s=dt)  # type: ignore[arg-type]
    start = time.perf_counter()
    result = simulate(initial, settings=settings)
    wall = time.perf_counter() - start
    anomalous = pd.Series(result.label == Label.ANOMALOUS).groupby(initial.frequency_hz).mean()
    return 100.0 * anomalous, result.label, wall


def study(initial: InitialConditions, runs: list[tuple[str, float]]) -> pd.DataFrame:
    table = {}
    labels = {}
    for scheme, dt in runs:
        pct, lab, wall = fractions(initial, scheme, dt)
        name = f"{scheme} {dt * 1e3:g} ms"
        table[name] = pct
        labels[name] = lab
        print(f"  {name:>16}: {wall:7.1f} s", flush=True)
    df = pd.DataFrame(table)
    df.loc["overall"] = [100.0 * (labels[c] == Label.ANOMALOUS).mean() for c in df.columns]
    ref = list(labels)[-1]
    df.loc["flips vs " + ref] = [100.0 * (labels[c] != labels[ref]).mean() for c in df.columns]
    return df


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rk4-dts", type=floats, default=[0.01, 0.005, 0.002, 0.001, 0.0005])
    parser.add_argument("--paper-dts", type=floats, default=[5e-4, 1e-4])
    parser.add_argument("--paper-n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pd.set_option("display.width", 200)
    design = CampaignDesign()
    initial = design.sample(args.seed)
    print(f"rk4 on the paper campaign ({len(initial)} rollers), anomalous %:")
    rk4 = study(initial, [("rk4", dt) for dt in sorted(args.rk4_dts, reverse=True)])
    print(rk4.round(3).to_string())
    if args.paper_n > 0:
        block = np.arange(len(initial)) % design.n_per_frequency < args.paper_n
        sub = initial.take(block)
        print(f"\nrotate-project (paper) on {len(sub)} rollers, against rk4 at the finest dt:")
        runs = [("paper", dt) for dt in sorted(args.paper_dts, reverse=True)]
        paper = study(sub, [*runs, ("rk4", min(args.rk4_dts))])
        print(paper.round(3).to_string())


if __name__ == "__main__":
    main()
