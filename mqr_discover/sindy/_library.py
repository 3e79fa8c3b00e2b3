"""The candidate library of SINDy: monomials of the state times monomials of the inputs.

Variables, in the scaled units (docs/model.md) and in this order:
state ``vx vy`` [µm/s], ``mx my mz`` [pAm2 = 1e-12 A m²]; inputs ``Bx By`` [mT], ``dBx dBy``
[mT/s]. A feature is a monomial named as in ``sindy.json`` (docs/file-format.md): factors in variable order, separated by
one space, powers written ``^k`` (``"mx my By"``, ``"my^2 Bx"``, ``"1"`` for the constant).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from pysindy.feature_library.base import BaseFeatureLibrary, x_sequence_or_item
from pysindy.utils import AxesArray, comprehend_axes
from sklearn.utils.validation import check_is_fitted

STATE: tuple[str, ...] = ("vx", "vy", "mx", "my", "mz")
"""State variables, i.e. the equations (left-hand sides d/dt)."""
INPUTS: tuple[str, ...] = ("Bx", "By", "dBx", "dBy")
"""Known inputs (the applied field and its time derivative)."""
VARIABLES: tuple[str, ...] = STATE + INPUTS

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


def monomial_name(exponents: Sequence[int], variables: Sequence[str] = VARIABLES) -> str:
    """Name of the monomial ``prod(variables ** exponents)`` (``"1"`` if all are zero)."""
    factors = [
        name if k == 1 else f"{name}^{k}"
        for name, k in zip(variables, exponents, strict=True)
        if k > 0
    ]
    return " ".join(factors) or "1"


def parse_monomial(name: str, variables: Sequence[str] = VARIABLES) -> tuple[int, ...]:
    """Inverse of :func:`monomial_name`; raises ``ValueError`` on unknown factors."""
    exps = [0] * len(variables)
    if name.strip() == "1":
        return tuple(exps)
    for factor in name.split(" "):
        base, _, power = factor.partition("^")
        if base not in variables:
            raise ValueError(f"unknown variable {base!r} in monomial {name!r}")
        exps[list(variables).index(base)] += int(power) if power else 1
    return tuple(exps)


def _monomials(n_vars: int, max_degree: int) -> list[tuple[int, ...]]:
    """Exponent tuples of all monomials of total degree <= max_degree, by degree then lexically."""
    out = []
    for degree in range(max_degree + 1):
        for combo in itertools.combinations_with_replacement(range(n_vars), degree):
            exps = [0] * n_vars
            for i in combo:
                exps[i] += 1
            out.append(tuple(exps))
    return out


def tensor_exponents(state_degree: int = 2, input_degree: int = 2) -> IntArray:
    """All products (state monomial of degree <= ``state_degree``) x (input monomial of degree
    <= ``input_degree``), constant included.

    Returns
    -------
    ndarray of int64, shape (n_terms, 9)
        Exponents over :data:`VARIABLES`, ordered by state monomial, then input monomial.
    """
    state = _monomials(len(STATE), state_degree)
    inputs = _monomials(len(INPUTS), input_degree)
    return np.array([s + u for s in state for u in inputs], dtype=np.int64).reshape(
        -1, len(VARIABLES)
    )


def evaluate_monomials(exponents: IntArray, z: FloatArray) -> FloatArray:
    """Evaluate monomials on samples.

    Parameters
    ----------
    exponents : ndarray of int, shape (n_terms, n_vars)
    z : ndarray, shape (n_samples, n_vars)

    Returns
    -------
    ndarray, shape (n_samples, n_terms)
    """
    z = np.asarray(z, dtype=np.float64)
    max_power = int(exponents.max(initial=0))
    # powers[k] = z ** k, so that a column is a product of table look-ups.
    powers = np.ones((max_power + 1, *z.shape))
    for k in range(1, max_power + 1):
        powers[k] = powers[k - 1] * z
    out = np.ones((z.shape[0], len(exponents)))
    for j, exps in enumerate(exponents):
        for i in np.flatnonzero(exps):
            out[:, j] *= powers[exps[i], :, i]
    return out


class MonomialLibrary(BaseFeatureLibrary):
    """pysindy feature library of a fixed list of monomials.

    Parameters
    ----------
    exponents : array_like of int, shape (n_terms, n_vars)
        One row per feature: the power of each input column (state then control inputs, as
        pysindy concatenates them).
    variables : sequence of str, length n_vars
        Names used by :meth:`get_feature_names` when pysindy passes none.

    Attributes
    ----------
    n_features_in_ : int
    n_output_features_ : int
    """

    def __init__(self, exponents: IntArray, variables: Sequence[str] = VARIABLES) -> None:
        self.exponents = exponents
        self.variables = variables

    @x_sequence_or_item
    def fit(self, x_full: list[AxesArray], y: object = None) -> MonomialLibrary:
        """Check the number of input columns against ``exponents``; returns self."""
        exps = np.asarray(self.exponents)
        n_features = x_full[0].shape[x_full[0].ax_coord]
        if exps.ndim != 2 or exps.shape[1] != n_features:
            raise ValueError(f"exponents must have shape (n_terms, {n_features}), got {exps.shape}")
        self.n_features_in_ = n_features
        self.n_output_features_ = exps.shape[0]
        return self

    @x_sequence_or_item
    def transform(self, x_full: list[AxesArray]) -> list[AxesArray]:
        """Feature matrix of each trajectory, shape (n_samples, n_terms)."""
        check_is_fitted(self, "n_output_features_")
        exps = np.asarray(self.exponents, dtype=np.int64)
        out = []
        for x in x_full:
            if x.shape[-1] != self.n_features_in_:
                raise ValueError("x shape does not match training shape")
            flat = np.asarray(x).reshape(-1, x.shape[-1])
            theta = evaluate_monomials(exps, flat).reshape(*x.shape[:-1], len(exps))
            out.append(AxesArray(theta, comprehend_axes(theta)))
        return out

    def get_feature_names(self, input_features: Sequence[str] | None = None) -> list[str]:
        """Monomial names over ``input_features`` (default :attr:`variables`)."""
        names = list(self.variables) if input_features is None else list(input_features)
        return [monomial_name(e, names) for e in np.asarray(self.exponents)]
