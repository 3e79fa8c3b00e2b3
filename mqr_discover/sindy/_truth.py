"""The true equations (docs/model.md), expanded into monomials from the model parameters.

The equations are written once in their structural form (Ω_z, Ω_xy = c (−v_y, v_x), the drift
g m_z B) and expanded with a small polynomial algebra, so the coefficients always follow the
dataset's parameters; with μ_⊥ ≠ μ_r the two cancelled terms come back on their own.
"""

from __future__ import annotations

from collections.abc import Mapping

from reference_model import MT_PER_T, PAM2_PER_AM2, UM_PER_M, RollerParameters

from ._library import STATE, VARIABLES, monomial_name

# Scaled units: µm, s, pAm2 = 1e-12 A m², mT.
_M_PER_UM = 1.0 / UM_PER_M
_AM2_PER_PAM2 = 1.0 / PAM2_PER_AM2
_T_PER_MT = 1.0 / MT_PER_T


class Poly:
    """A polynomial over :data:`VARIABLES`: ``{exponent tuple: coefficient}``."""

    def __init__(self, terms: Mapping[tuple[int, ...], float] | None = None) -> None:
        self.terms = {e: c for e, c in (terms or {}).items() if c != 0.0}

    @classmethod
    def var(cls, name: str) -> Poly:
        exps = [0] * len(VARIABLES)
        exps[VARIABLES.index(name)] = 1
        return cls({tuple(exps): 1.0})

    def __add__(self, other: Poly) -> Poly:
        out = dict(self.terms)
        for e, c in other.terms.items():
            out[e] = out.get(e, 0.0) + c
        return Poly(out)

    def __neg__(self) -> Poly:
        return Poly({e: -c for e, c in self.terms.items()})

    def __sub__(self, other: Poly) -> Poly:
        return self + (-other)

    def __mul__(self, other: Poly | float) -> Poly:
        if not isinstance(other, Poly):
            return Poly({e: c * other for e, c in self.terms.items()})
        out: dict[tuple[int, ...], float] = {}
        for e1, c1 in self.terms.items():
            for e2, c2 in other.terms.items():
                e = tuple(a + b for a, b in zip(e1, e2, strict=True))
                out[e] = out.get(e, 0.0) + c1 * c2
        return Poly(out)

    __rmul__ = __mul__


def scaled_constants(params: RollerParameters) -> dict[str, float]:
    """c [1/µm], μ_r and μ_⊥ [1/(s pAm2 mT)] and g [µm/(s pAm2 mT)] in the scaled units."""
    torque = _AM2_PER_PAM2 * _T_PER_MT  # N m of one pAm2 x mT
    return {
        "c": params.c * _M_PER_UM,
        "mu_r": params.mu_r * torque,
        "mu_perp": params.mu_perp * torque,
        "g": params.g * torque / _M_PER_UM,
    }


def true_equations(params: RollerParameters, *, tol: float = 1e-12) -> dict[str, dict[str, float]]:
    """The right-hand sides of the five equations (docs/model.md) as ``{equation: {monomial name: coefficient}}``.

    Parameters
    ----------
    params : RollerParameters
        SI parameters (e.g. ``Dataset.params``).
    tol : float
        Coefficients below ``tol`` times the largest of an equation are cancellations, dropped.

    Returns
    -------
    dict
        Keyed by ``vx vy mx my mz``; 18 terms with μ_⊥ = μ_r, 22 otherwise.
    """
    k = scaled_constants(params)
    vx, vy, mx, my, mz, bx, by, dbx, dby = (Poly.var(n) for n in VARIABLES)
    c, mu_r, mu_perp, g = k["c"], k["mu_r"], k["mu_perp"], k["g"]
    omega_z = mu_perp * (mx * by - my * bx)
    power = vx * mx + vy * my  # v · m_xy, the rolling torque's work
    rhs = {
        "vx": -1.0 * omega_z * (vy - g * mz * by) - mu_r * power * bx + g * mz * dbx,
        "vy": omega_z * (vx - g * mz * bx) - mu_r * power * by + g * mz * dby,
        "mx": c * vx * mz - omega_z * my,
        "my": c * vy * mz + omega_z * mx,
        "mz": -c * power,
    }
    out: dict[str, dict[str, float]] = {}
    for eq in STATE:
        terms = rhs[eq].terms
        biggest = max(abs(v) for v in terms.values())
        out[eq] = {
            monomial_name(e): float(v) for e, v in sorted(terms.items()) if abs(v) > tol * biggest
        }
    return out
