"""The likelihood profile of μ_⊥/μ_r against its Wald interval, on one selection of
``fit-sindy --tracks``: μ_⊥/μ_r held at a value (the truth, each end of the interval), every
other unknown refitted, and Δχ² printed beside z² of the Wald interval. Where they agree, the
interval is the likelihood's, and a miss is the estimate's own error.

python bench/law_profile.py 'tracks/a0.01-n0.1-fps50-s10-f*' --truth 1.6
python bench/law_profile.py 'tracks/...-f*' --truth 1.6 --step-factor 0.25   # a finer RK4 step

The tracks directories are those ``bench/law_detection.py --out DIR`` keeps.
"""

from __future__ import annotations

import argparse
import glob

import mqr_discover.law._run as law_run
from mqr_discover.law import _fit, _terms, fit_moment_law


def held_chi2(selector, final, q) -> float:
    """χ² of the selected law refitted from ``final`` with μ_⊥/μ_r (shared unknown 1) held at
    its value in ``q``."""
    sol = _fit.fit_law(selector.ev, final.law, q, final.thetas, max_iter=300, hold=(1,))
    return sol.chi2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pattern", help="glob of the tracks directories of one recording set")
    ap.add_argument("--truth", type=float, required=True, help="the true mu_perp/mu_r")
    ap.add_argument("--step-factor", type=float, default=1.0, help="scale the RK4 step limits")
    args = ap.parse_args()
    _fit.MAX_DT_S *= args.step_factor
    _terms.MAX_ROTATION *= args.step_factor
    kept = {}
    result = law_run._result

    def keep(prob, selector, selected, *a, **k):
        kept.update(prob=prob, selector=selector, selected=selected)
        return result(prob, selector, selected, *a, **k)

    law_run._result = keep
    res = fit_moment_law(sorted(glob.glob(args.pattern)))
    prob, selector = kept["prob"], kept["selector"]
    final = selector.fits[kept["selected"]]
    se = final.standard_error(1) / prob.mu_r
    value = final.q[1] / prob.mu_r
    print(f"selected {res.selected}, chi2/dof {final.chi2_per_dof:.4f} over {final.dof} dof")
    print(
        f"mu_perp/mu_r {value:.5f}, Wald se {se:.5f}, z of the truth {(value - args.truth) / se:.2f}"
    )
    base = held_chi2(selector, final, final.q)
    for target in (args.truth, value + 1.96 * se, value - 1.96 * se):
        q = final.q.copy()
        q[1] = target * prob.mu_r
        dchi2 = held_chi2(selector, final, q) - base
        print(
            f"held at {target:.5f}: delta chi2 {dchi2:.3f} (over the noise scale {dchi2 / final.scale:.3f})"
        )


if __name__ == "__main__":
    main()
