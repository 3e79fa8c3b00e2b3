"""Calibration of the common mobility μ_eff: anomalous fraction per frequency and overall.

    python bench/calibration.py                         # 1e13 … 1e15, 2,000 rollers per f
    python bench/calibration.py --mobilities 3e13,5e13,8e13 --n-per-frequency 10000

The paper reports 3,220 anomalous rollers out of 100,000 (3.2 %); the default μ_eff = 5e13
1/(N m s) is where this sweep crosses ≈ 3 % (README, "Calibration").
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from reference_model import (
    CampaignDesign,
    Label,
    RollerParameters,
    SimulationSettings,
    largest_stable_dt,
    simulate,
)

PAPER_FRACTION_PCT = 3.22


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--mobilities",
        type=lambda s: [float(v) for v in s.split(",")],
        default=[1e13, 2e13, 3e13, 5e13, 1e14, 2e14, 5e14, 1e15],
    )
    parser.add_argument("--n-per-frequency", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    initial = CampaignDesign(n_per_frequency=args.n_per_frequency).sample(args.seed)
    rows = {}
    for mu in args.mobilities:
        params = RollerParameters(mu_r=mu, mu_perp=mu, mu_t=mu)
        # far from the default mobility the default 5 ms step is too large for RK4
        dt = largest_stable_dt(initial, params, SimulationSettings())
        result = simulate(initial, params, SimulationSettings(dt_s=dt))
        anomalous = result.label == Label.ANOMALOUS
        row = 100.0 * pd.Series(anomalous).groupby(initial.frequency_hz).mean()
        row["overall"] = 100.0 * anomalous.mean()
        row["straight"] = 100.0 * (result.label == Label.STRAIGHT).mean()
        rows[f"{mu:.0e}"] = row
    table = pd.DataFrame(rows).T
    table.index.name = "mu_eff"
    pd.set_option("display.width", 200)
    print(f"anomalous % per frequency [Hz] ({args.n_per_frequency} rollers each, seed {args.seed})")
    print(table.round(2).to_string())
    overall = table["overall"].to_numpy()
    mus = np.array(args.mobilities)
    crossing = [
        (mus[i], mus[i + 1])
        for i in range(len(mus) - 1)
        if (overall[i] - PAPER_FRACTION_PCT) * (overall[i + 1] - PAPER_FRACTION_PCT) <= 0
    ]
    print(
        f"paper: {PAPER_FRACTION_PCT} % overall; crossed between: "
        + (", ".join(f"{a:.0e}-{b:.0e}" for a, b in crossing) or "none")
    )


if __name__ == "__main__":
    main()
