"""How large may the RK4 rotation per step |Ω| dt be before labels change? Sets the guard.

    python bench/rk4_guard.py                       # 300 rollers x 6 mobilities, 1 s
    python bench/rk4_guard.py --n 600 --duration 2

For each mobility (all three equal) the same rollers (the quick design) are simulated with
steps dt = 10 ms / k chosen so that the largest per-roller rotation bound |Ω| dt of the batch
takes values from 0.1 to 16 rad, and with a reference step whose bound is at most 0.01 rad (checked
against half that step). Each roller's own bound ``(c |v|max + μ⊥ |m| B0) dt`` is paired with
whether its label differs from the reference; the table gives the flip rate and the largest
turning-angle error per bin of that bound, over all mobilities, and the last printed line the
largest bound up to which no roller's label flips and no turning angle is off by more than the
label threshold. The guard
(``reference_model._simulate.RK4_MAX_ROTATION``) is switched off while measuring.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pandas as pd

import reference_model._simulate as sim
from reference_model import CampaignDesign, RollerParameters, SimulationSettings, simulate

MOBILITIES = (1e13, 5e13, 2e14, 1e15, 1e16, 2.3e16)
TARGETS = (0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0, 16.0)
EDGES = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.85, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6, 8.0, np.inf)


def run(initial, params: RollerParameters, k: int, duration: float):  # type: ignore[no-untyped-def]
    settings = SimulationSettings(dt_s=0.01 / k, duration_s=duration)
    return simulate(initial, params, settings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=300, help="rollers (over 3 frequencies)")
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    guard = sim.RK4_MAX_ROTATION
    sim.RK4_MAX_ROTATION = math.inf  # measure beyond the guard
    design = CampaignDesign(frequencies_hz=(0.46, 1.5, 2.0), n_per_frequency=args.n // 3)
    initial = design.sample(args.seed)
    rows = []
    for mobility in MOBILITIES:
        params = RollerParameters(mu_r=mobility, mu_perp=mobility, mu_t=mobility)
        per_roller = sim.rotation_per_step(initial, params, 0.01)  # |Ω| bound x 10 ms
        k_ref = max(1, math.ceil(per_roller.max() / 0.01))
        start = time.perf_counter()
        ref = run(initial, params, k_ref, args.duration)
        check = run(initial, params, 2 * k_ref, args.duration)
        ref_flips = int((ref.label != check.label).sum())
        print(
            f"mobility {mobility:.2g}: reference dt {0.01 / k_ref:.3g} s "
            f"({time.perf_counter() - start:.1f} s); flips against dt/2: {ref_flips}",
            flush=True,
        )
        ks = sorted({max(1, math.ceil(per_roller.max() / t)) for t in TARGETS})
        for k in ks:
            res = run(initial, params, k, args.duration)
            rows.append(
                pd.DataFrame(
                    {
                        "mobility": mobility,
                        "dt_s": 0.01 / k,
                        "rotation": per_roller / k,
                        "flip": res.label != ref.label,
                        "error_deg": np.abs(res.mean_turning_deg - ref.mean_turning_deg),
                        "reference_anomalous": float(np.mean(ref.label == 1)),
                        "anomalous": float(np.mean(res.label == 1)),
                    }
                )
            )
    df = pd.concat(rows, ignore_index=True)
    df["error_deg"] = df["error_deg"].fillna(np.inf)
    df["bin"] = pd.cut(df["rotation"], EDGES, right=True)
    table = df.groupby("bin", observed=True).agg(
        rollers=("flip", "size"),
        flips=("flip", "sum"),
        flip_pct=("flip", lambda f: 100.0 * f.mean()),
        max_error_deg=("error_deg", "max"),
    )
    print("\nper-roller rotation bound |Omega| dt [rad] -> label flips against the reference")
    print(table.to_string(float_format=lambda v: f"{v:.3g}"))
    runs = df.groupby(["mobility", "dt_s"]).agg(
        max_rotation=("rotation", "max"),
        flip_pct=("flip", lambda f: 100.0 * f.mean()),
        anomalous_pct=("anomalous", lambda a: 100.0 * a.iloc[0]),
        reference_pct=("reference_anomalous", lambda a: 100.0 * a.iloc[0]),
    )
    print("\nper run (anomalous %: this dt, reference)")
    print(runs.to_string(float_format=lambda v: f"{v:.3g}"))
    threshold = SimulationSettings().label_threshold_deg
    edge = 0.0
    for interval, row in table.iterrows():
        if row["flips"] > 0 or not row["max_error_deg"] < threshold:
            break
        edge = interval.right
    print(
        f"\nlabels unchanged and turning angles within the {threshold:g} deg label threshold of "
        f"the reference for every roller up to a rotation bound of {edge:g} rad per step; "
        f"guard in use: {guard:g} rad"
    )


if __name__ == "__main__":
    main()
