"""The true equations (docs/model.md), expanded into monomials from the model parameters.

The equations are written once in their structural form (Ω_z, Ω_xy = c (−v_y, v_x), the drift
g m_z B) and expanded with a small polynomial algebra, so the coefficients always follow the
dataset's parameters; with μ_⊥ ≠ μ_r the two cancelled terms come back on their own.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from reference_model import MT_PER_T, PAM2_PER_AM2, UM_PER_M, RollerParameters

from ._library import STATE, VARIABLES, monomial_name

# Scaled units: µm, s, pAm2 = 1e-12 A m², mT.
_M_PER_UM = 1.0 / UM_PER_M
_AM2_PER_PAM2 = 1.0 / PAM2_PER_AM2
_T_PER_MT = 1.0 / MT_PER_T


class Poly:
    """A polynomial over :data:`VARIABLES`: ``{exponent tuple: coefficient}``."""

    def __init__(self, terms: Mapping[tuple[int, ...], complex] | None = None) -> None:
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

    def __mul__(self, other: Poly | complex) -> Poly:
        if not isinstance(other, Poly):
            return Poly({e: c * other for e, c in self.terms.items()})
        out: dict[tuple[int, ...], complex] = {}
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
        Keyed by ``vx vy mx my mz``; 18 terms with μ_⊥ = μ_r, 20 otherwise (the two terms
        ``vy my Bx`` and ``vx mx By`` come back with coefficient μ_⊥ − μ_r).
    """
    return constants_equations(scaled_constants(params), tol=tol)


def constants_equations(
    k: Mapping[str, float], *, tol: float = 1e-12
) -> dict[str, dict[str, float]]:
    """:func:`true_equations` from the scaled constants ``c mu_r mu_perp g``
    (:func:`scaled_constants`); ``tol=0`` keeps every term that is not exactly zero, so that the
    coefficients are smooth functions of the constants."""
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
        biggest = max((abs(v) for v in terms.values()), default=0.0)
        out[eq] = {
            monomial_name(e): float(complex(v).real)
            for e, v in sorted(terms.items())
            if abs(v) > tol * biggest
        }
    return out


#: The structural constants the coefficients are linear in.
STRUCTURE: tuple[str, ...] = ("c", "mu_perp", "mu_perp*g", "mu_r", "g")


def structure_matrix(feature_names: list[str]) -> NDArray[np.float64]:
    """The truth as a linear function of the structural constants :data:`STRUCTURE`.

    Every true coefficient is a sum of one of c, μ_⊥, μ_⊥ g, μ_r, g (scaled units) times a
    fixed number: ``coef = basis @ kappa`` with ``kappa`` the five constants.

    Returns
    -------
    ndarray, shape (5, n_features, 5)
        ``[equation, feature, constant]``; true terms outside ``feature_names`` are left out
        (give the whole tensor library and reduce it, as :func:`~._estimate.structure` does).
    """
    index = {n: j for j, n in enumerate(feature_names)}
    out = np.zeros((len(STATE), len(feature_names), len(STRUCTURE)))
    probes = {
        "c": {"c": 1.0, "mu_r": 0.0, "mu_perp": 0.0, "g": 0.0},
        "mu_perp": {"c": 0.0, "mu_r": 0.0, "mu_perp": 1.0, "g": 0.0},
        "mu_r": {"c": 0.0, "mu_r": 1.0, "mu_perp": 0.0, "g": 0.0},
        "g": {"c": 0.0, "mu_r": 0.0, "mu_perp": 0.0, "g": 1.0},
        "both": {"c": 0.0, "mu_r": 0.0, "mu_perp": 1.0, "g": 1.0},
    }
    values = {name: constants_equations(k, tol=0.0) for name, k in probes.items()}
    for i, eq in enumerate(STATE):
        for name, col in (("c", 0), ("mu_perp", 1), ("mu_r", 3), ("g", 4)):
            for term, v in values[name][eq].items():
                if term in index:
                    out[i, index[term], col] += v
        for term, v in values["both"][eq].items():
            both = v - values["mu_perp"][eq].get(term, 0.0) - values["g"][eq].get(term, 0.0)
            if term in index:
                out[i, index[term], 2] += both
    return out
