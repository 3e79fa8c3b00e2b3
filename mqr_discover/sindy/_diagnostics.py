"""Identifiability of a library on given data: exact collinearities, condition number, groups.

Everything works on the Gram matrix of the library with columns scaled to unit RMS, so a
condition number compares terms by shape, not by unit. The Gram matrix squares the condition
number, so values above ≈ 1e7 only mean "numerically singular".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from ._library import INPUTS, STATE, monomial_name

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class DependentInput(TypedDict):
    """An input monomial that is a linear combination of earlier ones on the data."""

    term: str
    relation: str
    exponents: list[int]
    combination: list[tuple[list[int], float]]


def dependent_input_monomials(
    exponents: IntArray, inputs: FloatArray, *, tol: float = 1e-8
) -> list[DependentInput]:
    """Input monomials of the library that are linear combinations of earlier ones on the data.

    Such a relation (``Bx dBx + By dBy = 0`` for any rotating field; ``Bx^2 + By^2 = B0^2`` at a
    single field magnitude; ``dBx = ω By`` at a single frequency) makes every library term that
    carries the dependent input factor an exact alias of others, whatever the state factor.

    Parameters
    ----------
    exponents : ndarray of int, shape (n_terms, 9)
        The library, over state then inputs.
    inputs : ndarray, shape (n_samples, 4)
        The input samples ``Bx By dBx dBy`` of all trajectories.
    tol : float
        A column is dependent if its least-squares residual on the kept earlier columns is below
        ``tol`` times its norm.

    Returns
    -------
    list of DependentInput
        Per dependent monomial: ``term`` (its name), ``relation`` (``"term = a * t1 + ..."``),
        ``exponents`` (over :data:`INPUTS`) and ``combination`` (the relation as
        ``(exponents, coefficient)`` pairs over the kept input monomials), in library order.
    """
    n_state = len(STATE)
    unique: list[tuple[int, ...]] = []
    for e in np.asarray(exponents)[:, n_state:]:
        key = tuple(int(v) for v in e)
        if key not in unique:
            unique.append(key)
    columns = []
    for key in unique:
        col = np.ones(len(inputs))
        for i, k in enumerate(key):
            if k:
                col = col * inputs[:, i] ** k
        columns.append(col)
    kept: list[int] = []
    dependent: list[DependentInput] = []
    for j, col in enumerate(columns):
        norm = np.linalg.norm(col)
        if norm == 0:
            dependent.append(
                {
                    "term": monomial_name(unique[j], INPUTS),
                    "relation": "= 0",
                    "exponents": list(unique[j]),
                    "combination": [],
                }
            )
            continue
        if kept:
            basis = np.column_stack([columns[i] for i in kept])
            coef, *_ = np.linalg.lstsq(basis, col, rcond=None)
            residual = np.linalg.norm(col - basis @ coef) / norm
        else:
            coef, residual = np.zeros(0), np.float64(1.0)
        if residual < tol:
            parts = [
                _signed_term(c, monomial_name(unique[i], INPUTS))
                for c, i in zip(coef, kept, strict=True)
                if abs(c) * np.linalg.norm(columns[i]) > 1e-6 * norm
            ]
            dependent.append(
                {
                    "term": monomial_name(unique[j], INPUTS),
                    "relation": f"{monomial_name(unique[j], INPUTS)} = {_join(parts)}",
                    "exponents": list(unique[j]),
                    "combination": [
                        (list(unique[i]), float(c)) for c, i in zip(coef, kept, strict=True)
                    ],
                }
            )
        else:
            kept.append(j)
    return dependent


def drop_input_factors(exponents: IntArray, dependent: Sequence[DependentInput]) -> IntArray:
    """The library without the terms whose input factor is one of ``dependent``."""
    bad: set[tuple[int, ...]] = {tuple(d["exponents"]) for d in dependent}
    n_state = len(STATE)
    keep = [tuple(int(v) for v in e[n_state:]) not in bad for e in exponents]
    return np.asarray(exponents)[np.array(keep, dtype=bool)]


def gram_diagnostics(
    gram: FloatArray,
    feature_names: Sequence[str],
    *,
    group_ratio: float = 1e-2,
    member_weight: float = 0.2,
    max_groups: int = 8,
) -> dict[str, object]:
    """Condition number and nearly collinear groups from a Gram matrix of unit-RMS columns.

    Parameters
    ----------
    gram : ndarray, shape (n_features, n_features)
        ``Θᵀ Θ / n`` with every column of Θ scaled to unit RMS.
    feature_names : sequence of str
    group_ratio : float
        A singular direction with σ / σ_max below this is reported as a collinear group.
    member_weight : float
        Terms with |weight| >= this in the unit singular vector form the group.
    max_groups : int
        The weakest directions reported at most.

    Returns
    -------
    dict
        ``condition_number`` (σ_max/σ_min of the scaled library), ``n_null_directions``
        (σ/σ_max < 1e-7: exact collinearities within the precision of a Gram), ``n_features``,
        ``smallest_singular_values`` (relative to σ_max, weakest first) and ``collinear_groups``:
        per weak direction ``sigma_rel`` and ``terms`` ({name: weight}), weakest first.
    """
    evals, evecs = np.linalg.eigh(0.5 * (gram + gram.T))
    sigma = np.sqrt(np.clip(evals, 0.0, None))
    s_max = sigma[-1]
    s_min = sigma[0]
    cond = float(s_max / s_min) if s_min > 0 else float("inf")
    groups = []
    for k in range(min(max_groups, len(sigma))):
        rel = sigma[k] / s_max
        if rel >= group_ratio:
            break
        v = evecs[:, k]
        v = v * np.sign(v[np.argmax(np.abs(v))])
        members = np.flatnonzero(np.abs(v) >= member_weight)
        members = members[np.argsort(-np.abs(v[members]))]
        groups.append(
            {
                "sigma_rel": float(rel),
                "terms": {feature_names[int(i)]: round(float(v[i]), 3) for i in members},
            }
        )
    return {
        "condition_number": cond,
        "n_null_directions": int(np.sum(sigma < 1e-7 * s_max)),
        "n_features": len(feature_names),
        "smallest_singular_values": [float(s / s_max) for s in sigma[:5]],
        "collinear_groups": groups,
    }


def _signed_term(coefficient: float, name: str) -> str:
    """``+ 125.44``, ``- Bx^2``, ``+ 2 Bx dBx``: one term of a relation, readably."""
    sign = "-" if coefficient < 0 else "+"
    size = abs(coefficient)
    if name == "1":
        return f"{sign} {size:.6g}"
    if abs(size - 1.0) < 1e-9:
        return f"{sign} {name}"
    return f"{sign} {size:.6g} {name}"


def _join(parts: list[str]) -> str:
    """Signed terms as a right-hand side: ``125.44 - Bx^2``, ``-Bx dBx``, ``0``."""
    text = " ".join(parts)
    if text.startswith("+ "):
        return text[2:]
    if text.startswith("- "):
        return "-" + text[2:]
    return text or "0"
