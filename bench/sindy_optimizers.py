"""Optimizers and formulations of ``fit-sindy``, measured on ``--preset sindy`` data.

Same data, noise, seeds, cross-validated 1-SE
threshold selection, scores and held-out rollouts as ``mqr-discover fit-sindy``; only
``SindySettings.optimizer`` / ``formulation`` / ``library`` change. The truth is used only for scoring.

    .venv/bin/python bench/sindy_optimizers.py                 # generates the data in a temp dir
    .venv/bin/python bench/sindy_optimizers.py --data data/sindy --noise 0,0.1 --methods stlsq,weak

Prints one row per (method, noise): support F1, precision, recall, coefficient error, rollout
error over 1 s on the held-out rollers (mean / max) and wall time (fit + rollouts).
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import pandas as pd

from mqr_discover import PRESETS, generate
from mqr_discover.sindy import SindySettings, fit_sindy

MONO = {"library": "monomial"}
METHODS: dict[str, SindySettings] = {
    # STLSQ on derivatives (finite differences, Savitzky-Golay under noise), every monomial in
    # every equation: the first default.
    "stlsq": SindySettings(formulation="strong", **MONO),
    # STLSQ, then the bootstrap resamples of the trajectories at the selected thresholds:
    # median coefficients, kept if the inclusion probability is >= 0.5.
    "ensemble": SindySettings(formulation="strong", optimizer="ensemble", **MONO),
    # pysindy SR3, L0 penalty equivalent to the same thresholds, refitted on its support.
    "sr3": SindySettings(formulation="strong", optimizer="sr3", **MONO),
    # Weak form (pysindy WeakPDELibrary over the same monomials), STLSQ: the second default.
    "weak": SindySettings(formulation="weak", **MONO),
    # Weak form and the trajectory bootstrap.
    "weak+ensemble": SindySettings(formulation="weak", optimizer="ensemble", **MONO),
    # Weak form, rotation-covariant candidates thresholded on the monomials: the default now.
    "weak+symmetric": SindySettings(),
}


def markdown(table: pd.DataFrame) -> str:
    """The table as Markdown (3 significant digits, F1 and friends 3 decimals)."""

    def cell(col: str, v: object) -> str:
        if isinstance(v, float):
            return f"{v:.3f}" if col in ("f1", "precision", "recall") else f"{v:.2g}"
        return str(v)

    lines = ["| " + " | ".join(table.columns) + " |", "|" + "---|" * len(table.columns)]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(cell(c, row[c]) for c in table.columns) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, help="dataset (default: generate --preset sindy)")
    ap.add_argument("--noise", default="0,0.01,0.05,0.1", help="noise fractions")
    ap.add_argument("--methods", default=",".join(METHODS), help="subset of " + ",".join(METHODS))
    ap.add_argument("--seed", type=int, default=0, help="seed as in fit-sindy --seed")
    ap.add_argument("--csv", type=Path, help="also write the table here")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            data = Path(tmp) / "sindy"
            generate(data, PRESETS["sindy"], seed=0)
        rows = []
        for noise in [float(v) for v in args.noise.split(",")]:
            for name in args.methods.split(","):
                start = time.perf_counter()
                fit = fit_sindy(data, noise=noise, seed=args.seed, settings=METHODS[name])
                wall = time.perf_counter() - start
                m = fit.metrics
                rows.append(
                    {
                        "method": name,
                        "noise": noise,
                        "f1": m["support_f1"],
                        "precision": m["support_precision"],
                        "recall": m["support_recall"],
                        "coef_err": m["coef_rel_error"],
                        "rollout_mean": m["rollout_rel_error"],
                        "rollout_max": m["rollout_rel_error_max"],
                        "n_terms": m["n_recovered_terms"],
                        "wall_s": wall,
                    }
                )
                print(
                    pd.DataFrame(rows[-1:]).to_string(
                        index=False, header=len(rows) == 1, float_format=lambda v: f"{v:.3g}"
                    ),
                    flush=True,
                )
    table = pd.DataFrame(rows)
    print()
    print(markdown(table))
    if args.csv:
        table.to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
