"""How robust a label is to tiny perturbations of the initial state (docs/model.md)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._errors import InputError
from ._initial import InitialConditions
from ._parameters import RollerParameters, SimulationSettings
from ._simulate import simulate


def label_flip_rate(
    initial: InitialConditions,
    params: RollerParameters | None = None,
    settings: SimulationSettings | None = None,
    *,
    relative: float = 1e-9,
    repeats: int = 4,
    seed: int = 0,
    n_threads: int | None = None,
) -> tuple[NDArray[np.int8], NDArray[np.float64]]:
    """Labels of the rollers and how often each flips under a tiny perturbation.

    Parameters
    ----------
    initial : InitialConditions
        N rollers.
    params, settings :
        As in :func:`~reference_model.simulate`.
    relative : float
        Size of the relative perturbation (:meth:`InitialConditions.perturbed`).
    repeats : int
        Independent perturbations per roller.
    seed : int
        Seed of the perturbations.

    Returns
    -------
    labels : ndarray of int8, shape (N,)
        Labels of the unperturbed rollers.
    flip_rate : ndarray, shape (N,)
        Fraction of the perturbed copies whose label differs, in [0, 1].
    """
    if repeats < 1:
        raise InputError("repeats must be >= 1")
    base = simulate(initial, params, settings, n_threads=n_threads).label
    flips = np.zeros(len(initial))
    for child in np.random.SeedSequence(seed).spawn(repeats):
        other = simulate(initial.perturbed(relative, child), params, settings, n_threads=n_threads)
        flips += other.label != base
    return base, flips / repeats
