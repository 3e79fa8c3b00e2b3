"""``fit-sindy --truth none`` on data from an independent integrator (scipy solve_ivp, DOP853,
rtol 1e-10, tests/sindy_independent.py) with unequal mobilities and a manifest that states none:
the support recovered and the mobilities estimated, against the values the data were made with.

.venv/bin/python bench/sindy_independent.py                       # seed 2024, noise 0 and 10 %
.venv/bin/python bench/sindy_independent.py --levels 0,0.1,0.2 --data-seed 2025
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from sindy_independent import write_independent_dataset

from mqr_discover.sindy import fit_sindy
from mqr_discover.sindy._metrics import coef_rel_error, support_scores
from mqr_discover.sindy._run import truth_matrix
from mqr_discover.sindy._truth import true_equations
from reference_model import RollerParameters

TRUE = {"mu_r": 1e13, "mu_perp": 1e14, "mu_t": 5e13}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", default="0,0.1")
    ap.add_argument("--data-seed", type=int, default=2024)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = ap.parse_args()
    truth_terms = true_equations(RollerParameters(**TRUE))
    with tempfile.TemporaryDirectory() as tmp:
        data = write_independent_dataset(Path(tmp) / "ind", seed=args.data_seed, **TRUE)
        print(
            f"independent data: 120 rollers, 2 s every 5 ms, mobilities {TRUE}, seed "
            f"{args.data_seed}; manifest mobilities null"
        )
        print(
            "| noise | seed | F1 | coef. error | mu_r (error) [95 %] | mu_perp (error) [95 %] | "
            "mu_t (error) [95 %] | rollout (data) | wall [s] |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for level in (float(v) for v in args.levels.split(",")):
            for seed in args.seeds:
                start = time.perf_counter()
                fit = fit_sindy(data, noise=level, seed=seed, truth="none")
                wall = time.perf_counter() - start
                _names, truth = truth_matrix(truth_terms, fit.feature_names)
                coef = np.zeros_like(truth)
                coef[:, : fit.coefficients.shape[1]] = fit.coefficients
                s = support_scores(coef, truth)
                cells = []
                for k in ("mu_r", "mu_perp", "mu_t"):
                    v = fit.estimated.value[k]
                    lo, hi = fit.estimated.interval[k]
                    cells.append(f"{v:.4g} ({100 * (v / TRUE[k] - 1):+.2f} %) [{lo:.4g}, {hi:.4g}]")
                print(
                    f"| {100 * level:g} % | {seed} | {s['support_f1']:.3f} | "
                    f"{coef_rel_error(coef, truth):.2e} | {' | '.join(cells)} | "
                    f"{fit.metrics['rollout_rel_error_data']:.2e} | {wall:.0f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
