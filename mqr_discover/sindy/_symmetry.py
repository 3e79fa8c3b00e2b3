"""Candidate terms that respect the model's symmetry: rotations about z.

Turning every in-plane vector (v, m_xy, B, dB/dt) by the same angle about z maps a solution of
the MQR equations onto a solution (docs/model.md: the plane is isotropic, m_z is unchanged).
Written with the complex variables ``v = vx + i vy``, ``m = mx + i my``, ``B``, ``dB`` and their
conjugates (weights +1 and -1, ``mz`` weight 0), the rate of ``v`` (and of ``m``) is then a sum
of complex monomials of total weight +1 with complex coefficients, and the rate of ``mz`` a real
combination of monomials of weight 0. Each such term is a fixed combination of the real
monomials of :mod:`._library`; a :class:`Group` holds those combinations as linear maps from
the group's parameters to the coefficients of the real monomials, so that the regression, the
scores and ``sindy.json`` stay in the real monomials.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._library import STATE, VARIABLES
from ._truth import Poly

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Complex state variables and inputs, with their weights under a rotation about z.
COMPLEX_STATE: tuple[str, ...] = ("v", "v*", "m", "m*", "mz")
COMPLEX_INPUTS: tuple[str, ...] = ("B", "B*", "dB", "dB*")
WEIGHT: dict[str, int] = {
    "v": 1,
    "v*": -1,
    "m": 1,
    "m*": -1,
    "mz": 0,
    "B": 1,
    "B*": -1,
    "dB": 1,
    "dB*": -1,
}
_CONJUGATE: dict[str, str] = {
    "v": "v*",
    "v*": "v",
    "m": "m*",
    "m*": "m",
    "mz": "mz",
    "B": "B*",
    "B*": "B",
    "dB": "dB*",
    "dB*": "dB",
}


@dataclass(frozen=True, eq=False)
class Group:
    """Equations that share parameters, and how the parameters give their coefficients.

    Attributes
    ----------
    equations : tuple of int
        Rows of :data:`STATE` (``(0, 1)`` for ``vx vy``).
    maps : ndarray, shape (n_equations, n_monomials, n_params)
        ``coef[equations[e]] = maps[e] @ params`` over the real monomials.
    names : list of str
        One per parameter, for the diagnostics.
    """

    equations: tuple[int, ...]
    maps: FloatArray
    names: list[str]

    @property
    def n_params(self) -> int:
        return int(self.maps.shape[2])


def monomial_groups(n_monomials: int) -> list[Group]:
    """Every monomial in every equation, independently: five groups of one equation."""
    eye = np.eye(n_monomials)[None]
    return [
        Group((e,), eye.copy(), [f"{STATE[e]}:{j}" for j in range(n_monomials)])
        for e in range(len(STATE))
    ]


def _complex_variables() -> dict[str, Poly]:
    vx, vy, mx, my, mz, bx, by, dbx, dby = (Poly.var(n) for n in VARIABLES)
    return {
        "v": vx + vy * 1j,
        "v*": vx - vy * 1j,
        "m": mx + my * 1j,
        "m*": mx - my * 1j,
        "mz": mz,
        "B": bx + by * 1j,
        "B*": bx - by * 1j,
        "dB": dbx + dby * 1j,
        "dB*": dbx - dby * 1j,
    }


def _monomials(names: Sequence[str], max_degree: int) -> list[tuple[str, ...]]:
    return [
        combo
        for degree in range(max_degree + 1)
        for combo in itertools.combinations_with_replacement(names, degree)
    ]


def _expand(factors: tuple[str, ...], variables: dict[str, Poly]) -> Poly:
    out = Poly({(0,) * len(VARIABLES): 1.0})
    for name in factors:
        out = out * variables[name]
    return out


def _name(factors: tuple[str, ...]) -> str:
    return " ".join(factors) or "1"


def symmetric_groups(full: IntArray, state_degree: int = 2, input_degree: int = 2) -> list[Group]:
    """The rotation-covariant candidates as groups over the real monomials ``full``.

    Parameters
    ----------
    full : ndarray of int, shape (n_monomials, 9)
        The real tensor library (:func:`~._library.tensor_exponents` of the same degrees),
        which holds every real monomial of the expansions.
    state_degree, input_degree : int

    Returns
    -------
    list of Group
        ``vx vy`` (weight +1), ``mx my`` (weight +1) and ``mz`` (weight 0). For a vector
        equation each complex term ``phi`` gives two parameters, the real and imaginary part
        of its coefficient: ``(Re phi, Im phi)`` and ``(-Im phi, Re phi)`` as the
        coefficients of the two components.
    """
    index = {tuple(int(v) for v in row): i for i, row in enumerate(np.asarray(full))}
    variables = _complex_variables()
    terms = [
        s + u
        for s in _monomials(COMPLEX_STATE, state_degree)
        for u in _monomials(COMPLEX_INPUTS, input_degree)
    ]

    def parts(factors: tuple[str, ...]) -> tuple[FloatArray, FloatArray]:
        re, im = np.zeros(len(index)), np.zeros(len(index))
        for exps, c in _expand(factors, variables).terms.items():
            re[index[exps]] += complex(c).real
            im[index[exps]] += complex(c).imag
        return re, im

    groups = []
    for eqs in ((0, 1), (2, 3)):
        cols, names = [], []
        for factors in terms:
            if sum(WEIGHT[f] for f in factors) != 1:
                continue
            re, im = parts(factors)
            cols += [(re, im), (-im, re)]
            names += [_name(factors), "i " + _name(factors)]
        maps = np.stack(
            [np.column_stack([c[0] for c in cols]), np.column_stack([c[1] for c in cols])]
        )
        groups.append(Group(eqs, maps, names))
    cols_z, names_z = [], []
    for factors in terms:
        if sum(WEIGHT[f] for f in factors) != 0:
            continue
        conj = tuple(sorted((_CONJUGATE[f] for f in factors), key=_order))
        if tuple(map(_order, conj)) < tuple(map(_order, factors)):
            continue  # the conjugate term gives the same two real parts
        re, im = parts(factors)
        cols_z.append(re)
        names_z.append("Re " + _name(factors))
        if conj != factors:
            cols_z.append(im)
            names_z.append("Im " + _name(factors))
    groups.append(Group((4,), np.column_stack(cols_z)[None], names_z))
    return groups


def _order(name: str) -> int:
    return (COMPLEX_STATE + COMPLEX_INPUTS).index(name)
