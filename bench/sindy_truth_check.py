"""The truth check of ``fit-sindy``: false alarms on a right claim over seeds and noise levels,
and the detection of a wrong claim.

.venv/bin/python bench/sindy_truth_check.py right     # --preset sindy, 5 seeds x 0, 10, 20 %
.venv/bin/python bench/sindy_truth_check.py wrong     # made at (1e13, 1e14, 5e13), claim 5e13

Right: the project's own data (``--preset sindy``, dataset seed 0), the manifest's (true)
claim. Wrong: the same design simulated at mu_r 1e13, mu_perp 1e14, mu_t 5e13 and a manifest
that claims the default 5e13 for all three.
"""

from __future__ import annotations

import argparse
import dataclasses

from mqr_discover import PRESETS, simulate_campaign
from mqr_discover.sindy import fit_sindy
from reference_model import RollerParameters


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("case", choices=["right", "wrong"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--levels", default="0,0.1,0.2")
    args = ap.parse_args()
    preset = PRESETS["sindy"]
    if args.case == "right":
        ds = simulate_campaign(preset, seed=0)
    else:
        made = simulate_campaign(
            preset, seed=0, params=RollerParameters(mu_r=1e13, mu_perp=1e14, mu_t=5e13)
        )
        ds = dataclasses.replace(
            made, manifest=dataclasses.replace(made.manifest, params=RollerParameters())
        )
    print(
        "| noise | seed | consistent | largest excess (equation, z) | F1 vs claim | coef. error vs claim |"
    )
    print("|---|---|---|---|---|---|")
    n = alarms = 0
    for level in (float(v) for v in args.levels.split(",")):
        for seed in args.seeds:
            fit = fit_sindy(ds, noise=level, seed=seed)
            check = fit.truth_check
            assert check is not None
            eq, w = max(check["per_equation"].items(), key=lambda kv: kv[1]["excess_error"])
            n += 1
            alarms += not check["consistent"]
            print(
                f"| {100 * level:g} % | {seed} | {check['consistent']} | {w['excess_error']:.2g} "
                f"(d{eq}/dt, z = {w['z']:.2g}) | {fit.metrics['support_f1']:.3f} | "
                f"{fit.metrics['coef_rel_error']:.2e} |",
                flush=True,
            )
    print(f"inconsistent in {alarms} of {n} fits")


if __name__ == "__main__":
    main()
