"""``fit-sindy --truth none`` across mobility ratios, noise levels and sampling intervals, on data
from an independent integrator (scipy solve_ivp, DOP853, rtol 1e-10: tests/sindy_independent.py)
whose manifests state no mobilities; beside plain pysindy (its weak form and default STLSQ over
the same monomials, at the threshold of its STLSQ that scores best against the truth) on the
same noisy data.

Per fit: support F1 against the truth the data were made with, the coefficient error, whether
each mobility's 95 % interval covers the truth, whether the fit warned that its support is
unstable (and whether it warned at all), the claim check of the right mobilities and of claims
10 % off in one mobility (both ways), and the wall time. Per cell (ratio × noise × sampling),
the means and counts; the last lines, the rates the issue asks for.

.venv/bin/python bench/sindy_stress.py                                   # the default grid
.venv/bin/python bench/sindy_stress.py --ratios 40 --noise 0.1,0.3 --seeds 20 --per-block 1
.venv/bin/python bench/sindy_stress.py --csv /tmp/stress.csv             # every fit, raw
.venv/bin/python bench/sindy_stress.py --report /tmp/stress.csv          # the tables again
.venv/bin/python bench/sindy_stress.py --data /tmp/stress-data ...       # keep the datasets

The coverage study of the mobility intervals (each mobility's 95 % interval should hold the
truth in >= 90 % of the seeds at every noise level), without plain pysindy:

.venv/bin/python bench/sindy_stress.py --ratios 1,1/40 --noise 0,0.1,0.3 --intervals 0.005 \
    --seeds 20 --per-block 2 --no-plain --csv /tmp/coverage.csv

prints, after the stress table, the coverage per mobility per cell with its number of seeds
and the 95 % Clopper-Pearson interval of the coverage, over all fits and over the fits whose
support is right (F1 = 1).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from sindy_independent import write_independent_dataset

from mqr_discover.sindy import fit_sindy
from mqr_discover.sindy._data import add_noise, load_data
from mqr_discover.sindy._estimate import check_claim
from mqr_discover.sindy._library import MonomialLibrary, tensor_exponents
from mqr_discover.sindy._metrics import coef_rel_error, support_scores
from mqr_discover.sindy._rows import WEAK_EXPECTED, weak_window
from mqr_discover.sindy._run import truth_matrix
from mqr_discover.sindy._settings import SindySettings
from reference_model import RollerParameters

#: μ_r, μ_⊥, μ̃_t [1/(N m s)] by ratio μ_⊥/μ_r (μ̃_t/μ_r in brackets): 40 (1.9), 1/40 (1/6.4),
#: near equal.
MOBILITIES = {
    "40": {"mu_r": 8e12, "mu_perp": 3.2e14, "mu_t": 1.5e13},
    "1/40": {"mu_r": 3.2e14, "mu_perp": 8e12, "mu_t": 5e13},
    "1": {"mu_r": 4e13, "mu_perp": 4.3e13, "mu_t": 3.8e13},
    "t40": {"mu_r": 1e13, "mu_perp": 2e13, "mu_t": 4e14},
    "t1/40": {"mu_r": 2e14, "mu_perp": 1e14, "mu_t": 5e12},
}
NAMES = ("mu_r", "mu_perp", "mu_t")
#: Thresholds of plain pysindy's STLSQ (normalised columns); the best F1 against the truth is
#: reported (its best case: the truth is not known in practice).
PLAIN_THRESHOLDS = (0.1, 1.0, 10.0, 100.0, 1000.0)


def plain_pysindy(data_dir: Path, noise: float, seed: int, truth: dict[str, Any]) -> float:
    """Best F1 over :data:`PLAIN_THRESHOLDS` of pysindy's weak form (``WeakPDELibrary`` over
    the same monomials, ``STLSQ`` with normalised columns) on the same noisy data
    (``fit_sindy``'s noise draw)."""
    import pysindy as ps
    from pysindy.utils import AxesArray

    from mqr_discover.sindy._regression import expected_warnings

    d = load_data(data_dir)
    noise_seed = np.random.SeedSequence(seed).spawn(4)[0]
    z = add_noise(d.z, noise, np.random.default_rng(noise_seed))
    full = tensor_exponents(2, 2)
    st = SindySettings()
    window = weak_window(d.t, st)
    np.random.seed(seed)  # noqa: NPY002  (pysindy draws its windows from the global generator)
    thetas, rates = [], []
    lib = None
    for zi, ti in zip(z, d.t, strict=True):
        x = AxesArray(zi, {"ax_sample": 0, "ax_coord": 1})
        with expected_warnings(WEAK_EXPECTED):
            if lib is None:
                lib = ps.WeakPDELibrary(
                    function_library=MonomialLibrary(full),
                    spatiotemporal_grid=ti - ti[0],
                    K=st.weak_subdomains,
                    H_xt=window.half_width_s,
                    p=st.weak_p,
                ).fit([x])
            thetas.append(np.asarray(lib.transform([x])[0]))
            rates.append(np.asarray(lib.convert_u_dot_integral(x[:, :5])))
    names = MonomialLibrary(full).fit(z[0]).get_feature_names()
    _names, tmat = truth_matrix(truth, names)
    best = 0.0
    for threshold in PLAIN_THRESHOLDS:
        opt = ps.STLSQ(threshold=threshold, normalize_columns=True)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, message=".*Sparsity param")
            opt.fit(np.concatenate(thetas), np.concatenate(rates))
        coef = np.zeros_like(tmat)
        coef[:, : len(names)] = opt.coef_
        best = max(best, float(support_scores(coef, tmat)["support_f1"]))
    return best


def one_fit(
    ratio: str,
    noise: float,
    interval: float,
    seed: int,
    per_block: int,
    duration: float,
    plain: bool,
    workdir: Path,
) -> dict[str, Any]:
    """One fit; the dataset (data seed 1000 + ``seed``) is written under ``workdir`` once and
    reused by the other noise levels."""
    true = MOBILITIES[ratio]
    params = RollerParameters(**true)
    from mqr_discover.sindy._truth import true_equations

    truth_terms = true_equations(params)
    data = workdir / f"r{ratio.replace('/', '_')}-s{seed}-n{per_block}-d{duration:g}-dt{interval:g}"
    if not data.exists():  # written whole, then renamed: a stopped run leaves no half dataset
        partial = data.with_name(data.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        write_independent_dataset(
            partial,
            seed=1000 + seed,
            n_per_block=per_block,
            duration_s=duration,
            interval_s=interval,
            **true,
        )
        partial.rename(data)
    start = time.perf_counter()
    fit = fit_sindy(data, noise=noise, seed=seed, truth="none")
    wall = time.perf_counter() - start
    plain_f1 = plain_pysindy(data, noise, seed, truth_terms) if plain else np.nan
    _names, tmat = truth_matrix(truth_terms, fit.feature_names)
    coef = np.zeros_like(tmat)
    coef[:, : fit.coefficients.shape[1]] = fit.coefficients
    scores = support_scores(coef, tmat)
    support_rules = ("support is not stable", "not the roller model's")
    row: dict[str, Any] = {
        "ratio": ratio,
        "noise": noise,
        "interval_s": interval,
        "seed": seed,
        "f1": scores["support_f1"],
        "coef_error": coef_rel_error(coef, tmat),
        "support_warned": any(r in w for w in fit.warnings for r in support_rules),
        "any_warning": bool(fit.warnings),
        "wall_s": wall,
        "plain_f1": plain_f1,
    }
    for k in NAMES:
        lo, hi = fit.estimated.interval[k]
        row[f"{k}_error"] = fit.estimated.value[k] / true[k] - 1
        row[f"{k}_lo"], row[f"{k}_hi"] = lo / true[k] - 1, hi / true[k] - 1
        row[f"{k}_covered"] = bool(lo <= true[k] <= hi)
    st = fit.settings
    right = check_claim(fit.model, params, fit.estimated, st)
    row["right_claim_flagged"] = not right["consistent"]
    missed = 0
    for k in NAMES:
        for factor in (0.9, 1.1):
            wrong = params.replace(**{k: true[k] * factor})
            missed += check_claim(fit.model, wrong, fit.estimated, st)["consistent"]
    row["wrong_claims_missed"] = missed
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--ratios", default="40,1/40,1")
    ap.add_argument("--noise", default="0,0.1,0.3")
    ap.add_argument("--intervals", default="0.005,0.05")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=0, help="Seeds first-seed .. + seeds - 1.")
    ap.add_argument("--per-block", type=int, default=2)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--no-plain", action="store_true", help="Skip plain pysindy.")
    ap.add_argument("--csv", type=Path, help="Write every fit's row here.")
    ap.add_argument(
        "--data",
        type=Path,
        help="Keep the independent datasets here and reuse those already written (default: a "
        "temporary directory, removed at the end).",
    )
    ap.add_argument(
        "--report", type=Path, nargs="+", help="Only print the tables of --csv files (joined)."
    )
    args = ap.parse_args()
    if args.report:
        report(pd.concat([pd.read_csv(p) for p in args.report], ignore_index=True))
        return
    rows = []
    print(
        f"independent data: {args.per_block} rollers per block x 3 fields x 5 frequencies, "
        f"{args.duration:g} s; seeds {args.first_seed}..{args.first_seed + args.seeds - 1}; "
        "manifests state no mobilities",
        flush=True,
    )
    workdir = args.data or Path(tempfile.mkdtemp(prefix="sindy-stress-"))
    workdir.mkdir(parents=True, exist_ok=True)
    cells = [
        (interval, ratio, noise, seed)
        for interval in (float(v) for v in args.intervals.split(","))
        for ratio in args.ratios.split(",")
        for seed in range(
            args.first_seed, args.first_seed + args.seeds
        )  # a stopped run holds every noise level of its seeds
        for noise in (float(v) for v in args.noise.split(","))
    ]
    try:
        for interval, ratio, noise, seed in cells:
            row = one_fit(
                ratio,
                noise,
                interval,
                seed,
                args.per_block,
                args.duration,
                not args.no_plain,
                workdir,
            )
            rows.append(row)
            if args.csv:  # after every fit: a stopped run keeps what it measured
                pd.DataFrame(rows).to_csv(args.csv, index=False)
            print(
                f"  ratio {ratio} noise {noise:g} dt {interval:g} seed {seed}: F1 "
                f"{row['f1']:.3f} (plain {row['plain_f1']:.3f}), warned "
                f"{row['any_warning']}, covered "
                f"{[row[f'{k}_covered'] for k in NAMES]}, {row['wall_s']:.0f} s",
                flush=True,
            )
    finally:
        if args.data is None:
            shutil.rmtree(workdir, ignore_errors=True)
    report(pd.DataFrame(rows))


def report(table: pd.DataFrame) -> None:
    """The tables: per cell, then the rates over the whole grid ("warned": any warning)."""
    if "support_warned" not in table:  # a CSV of the first version of this script
        table = table.assign(support_warned=table["unstable_warned"])
    cells = table.groupby(["interval_s", "ratio", "noise"], sort=False)
    print(
        "\n| dt [s] | mu_perp/mu_r | noise | fits | F1 mean (min) | plain pysindy F1 | coef. "
        "error | covered mu_r / mu_perp / mu_t | warned | right claim flagged | "
        "10 % claims missed | wall max [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (dt, ratio, noise), g in cells:
        cover = " / ".join(f"{int(g[f'{k}_covered'].sum())}" for k in NAMES)
        print(
            f"| {dt:g} | {ratio} | {100 * noise:g} % | {len(g)} | {g['f1'].mean():.3f} "
            f"({g['f1'].min():.3f}) | {g['plain_f1'].mean():.3f} | "
            f"{g['coef_error'].median():.2e} | {cover} | {int(g['any_warning'].sum())} | "
            f"{int(g['right_claim_flagged'].sum())} | {int(g['wrong_claims_missed'].sum())} of "
            f"{6 * len(g)} | {g['wall_s'].max():.0f} |"
        )
    coverage_report(table)
    bad = table[table["f1"] < 0.95]
    good = table[table["f1"] == 1.0]
    print(
        f"\nfits with F1 < 0.95: {len(bad)}, warned {int(bad['any_warning'].sum())} (by a "
        f"support rule {int(bad['support_warned'].sum())})"
    )
    print(
        f"fits with F1 = 1: {len(good)}, warned {int(good['any_warning'].sum())} (by a support "
        f"rule {int(good['support_warned'].sum())})"
    )
    cov = {k: float(table[f"{k}_covered"].mean()) for k in NAMES}
    print("interval coverage over all fits: " + ", ".join(f"{k} {v:.2f}" for k, v in cov.items()))
    print(
        f"claim check: right claims flagged {int(table['right_claim_flagged'].sum())} of "
        f"{len(table)}; claims 10 % off missed {int(table['wrong_claims_missed'].sum())} of "
        f"{6 * len(table)}"
    )


def coverage_report(table: pd.DataFrame) -> None:
    """Per cell, each mobility's interval coverage: covered / fits, the coverage's 95 %
    Clopper-Pearson interval, and the same over the fits whose support is right (F1 = 1)."""
    from scipy.stats import binomtest

    def cover(g: pd.DataFrame, k: str) -> str:
        n, hit = len(g), int(g[f"{k}_covered"].sum())
        if n == 0:
            return "-"
        ci = binomtest(hit, n).proportion_ci(confidence_level=0.95, method="exact")
        return f"{hit}/{n} = {hit / n:.2f} [{ci.low:.2f}, {ci.high:.2f}]"

    print(
        "\ninterval coverage (covered / fits = fraction [95 % Clopper-Pearson]); "
        "right supports: the fits with F1 = 1\n"
    )
    print(
        "| dt [s] | mu_perp/mu_r | noise | seeds | F1 < 1 | mu_r | mu_perp | mu_t | "
        "mu_r, right supports | mu_perp, right supports | mu_t, right supports |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (dt, ratio, noise), g in table.groupby(["interval_s", "ratio", "noise"], sort=False):
        right = g[g["f1"] == 1.0]
        print(
            f"| {dt:g} | {ratio} | {100 * noise:g} % | {len(g)} | {int((g['f1'] < 1).sum())} | "
            + " | ".join(cover(g, k) for k in NAMES)
            + " | "
            + " | ".join(cover(right, k) for k in NAMES)
            + " |"
        )


if __name__ == "__main__":
    main()
