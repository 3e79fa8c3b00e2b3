"""F1, coefficient error and rollout error of ``fit-sindy`` against noise, sampling interval
and rollers per block, beside plain pysindy (PolynomialLibrary(3), STLSQ at its best
threshold, chosen with the truth) on the same data.

.venv/bin/python bench/sindy_tables.py noise        # 0-50 % noise, seeds 0 1 2
.venv/bin/python bench/sindy_tables.py interval     # 5, 10, 20, 50 ms at 10 % noise
.venv/bin/python bench/sindy_tables.py rollers      # 1, 2, 4, 8 rollers per block at 10 %
.venv/bin/python bench/sindy_tables.py noise --seeds 0 --levels 0.3   # one cell

Each row: the data of ``--preset sindy`` (simulated with the dataset seed 0, overrides as
named), the noise seeded as ``fit-sindy --seed S``; the rollout error is the mean over the 15
held-out rollers of the reference simulator (1 s), both methods on the same rollers.
"""

from __future__ import annotations

import argparse
import re
import time
import warnings

import numpy as np

from mqr_discover import PRESETS, simulate_campaign
from mqr_discover.sindy import MQRSindy, fit_sindy, parse_monomial
from mqr_discover.sindy._data import add_noise, load_data
from mqr_discover.sindy._metrics import coef_rel_error, support_scores
from mqr_discover.sindy._rollout import rollout_errors
from mqr_discover.sindy._run import truth_matrix
from mqr_discover.sindy._truth import true_equations

NAMES = ["vx", "vy", "mx", "my", "mz", "Bx", "By", "dBx", "dBy"]
PYSINDY_THRESHOLDS = (1e-3, 0.01, 0.03, 0.1)


def plain_pysindy(data, noise: float, seed: int, held) -> dict[str, float]:
    """pysindy as a newcomer would use it: PolynomialLibrary(3) over states and inputs,
    STLSQ, default finite differences; the threshold that scores best against the truth."""
    import pysindy as ps
    from sklearn.exceptions import ConvergenceWarning

    noise_seed = np.random.SeedSequence(seed).spawn(4)[0]
    zn = add_noise(data.z, noise, np.random.default_rng(noise_seed))
    x = [zi[:, :5] for zi in zn]
    u = [zi[:, 5:] for zi in zn]
    truth_terms = true_equations(data.claimed)
    best: dict[str, float] | None = None
    for lam in PYSINDY_THRESHOLDS:
        model = ps.SINDy(
            feature_library=ps.PolynomialLibrary(degree=3), optimizer=ps.STLSQ(threshold=lam)
        )
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=ConvergenceWarning)
            warnings.filterwarnings("ignore", category=UserWarning, message=re.escape("Sparsity"))
            model.fit(x, t=data.t, u=u, feature_names=NAMES)
        names = [n.replace(" ", " ") for n in model.get_feature_names()]
        coef = np.asarray(model.coefficients())
        _names_all, truth = truth_matrix(truth_terms, names)
        full = np.zeros_like(truth)
        full[:, : len(names)] = coef
        s = support_scores(full, truth)
        row = {
            "f1": s["support_f1"],
            "coef": coef_rel_error(full, truth),
            "lam": lam,
            "names": names,
            "c": coef,
        }
        if best is None or row["f1"] > best["f1"]:
            best = row
    assert best is not None
    exps = np.array([parse_monomial(n) for n in best["names"]], dtype=np.int64)
    scale = np.concatenate(data.z)[:, :5].std(axis=0)
    model = MQRSindy.from_coefficients(best["names"], exps, best["c"], scale)
    try:
        errors, _ = rollout_errors(model, held)
        best["rollout"] = float(np.mean(errors))
    except ValueError:
        best["rollout"] = float("inf")
    return best


def row(ds, noise: float, seed: int, label: str) -> str:
    start = time.perf_counter()
    fit = fit_sindy(ds, noise=noise, seed=seed)
    wall = time.perf_counter() - start
    m = fit.metrics
    data = load_data(ds)
    held = fit.held_out
    ps_row = plain_pysindy(data, noise, seed, held)
    warn = "; ".join(w.split(":")[0] for w in fit.warnings) or ""
    return (
        f"| {label} | {seed} | {m['support_f1']:.3f} | {m['coef_rel_error']:.2e} | "
        f"{m['rollout_rel_error']:.2e} | {ps_row['f1']:.3f} | {ps_row['coef']:.2e} | "
        f"{ps_row['rollout']:.2e} | {wall:.0f} | {warn} |"
    )


HEAD = (
    "| {what} | seed | F1 | coef. error | rollout error | pysindy F1 | pysindy coef. error | "
    "pysindy rollout | wall [s] | warnings |\n|---|---|---|---|---|---|---|---|---|---|"
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("table", choices=["noise", "interval", "rollers"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--levels", default="0,0.1,0.2,0.3,0.4,0.5")
    args = ap.parse_args()
    preset = PRESETS["sindy"]
    if args.table == "noise":
        print(HEAD.format(what="noise"), flush=True)
        ds = simulate_campaign(preset, seed=0)
        for level in (float(v) for v in args.levels.split(",")):
            for seed in args.seeds:
                print(row(ds, level, seed, f"{100 * level:g} %"), flush=True)
    elif args.table == "interval":
        print(HEAD.format(what="interval, 10 % noise"), flush=True)
        for interval in (0.005, 0.01, 0.02, 0.05):
            ds = simulate_campaign(preset.with_overrides(trajectory_interval_s=interval), seed=0)
            for seed in args.seeds:
                print(row(ds, 0.1, seed, f"{1e3 * interval:g} ms"), flush=True)
    else:
        print(HEAD.format(what="rollers per block, 10 % noise"), flush=True)
        for n in (1, 2, 4, 8):
            over = preset.with_overrides(n_per_frequency=n, keep_per_frequency=n)
            ds = simulate_campaign(over, seed=0)
            for seed in args.seeds:
                print(row(ds, 0.1, seed, str(n)), flush=True)


if __name__ == "__main__":
    main()
