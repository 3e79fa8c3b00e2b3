"""Rollouts of a recovered model against the reference simulator on held-out rollers."""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import (
    PAM2_PER_AM2,
    UM_PER_M,
    CampaignDesign,
    InitialConditions,
    RollerParameters,
    simulate_trajectories,
)

from .._dataset import Dataset
from ._metrics import trajectory_rel_error
from ._model import IntegrationError, MQRSindy

if TYPE_CHECKING:
    from ._data import SindyData

FloatArray = NDArray[np.float64]

#: SI -> scaled units (µm/s, pAm2) of the state columns 2..6 of ``Trajectories.data``.
_STATE_SCALE = np.array([UM_PER_M, UM_PER_M, PAM2_PER_AM2, PAM2_PER_AM2, PAM2_PER_AM2])


@dataclass(frozen=True, eq=False)
class HeldOut:
    """Reference trajectories of held-out rollers, in scaled units.

    Attributes
    ----------
    initial : InitialConditions
    t_s : ndarray, shape (S,)
    states : ndarray, shape (K, S, 5)
        ``vx vy mx my mz`` [µm/s, pAm2] from the reference simulator.
    """

    initial: InitialConditions
    t_s: FloatArray
    states: FloatArray


def held_out_rollers(
    dataset: Dataset,
    rollers: pd.DataFrame,
    seed: int,
    params: RollerParameters,
    *,
    duration_s: float = 1.0,
) -> HeldOut:
    """Fresh rollers, one per (field, frequency) block of ``rollers``, simulated for
    ``duration_s``.

    The initial conditions follow the dataset's design (its speed and moment ranges, when it
    has one), drawn with ``seed`` (pick one other than the dataset's): new rollers the fit never
    saw. The simulator runs with ``params`` (the claimed truth) and the dataset's scheme and
    time step.
    """
    ranges: dict[str, Any] = {}
    if dataset.design is not None:
        ranges = {
            "speed_range_um_s": dataset.design.speed_range_um_s,
            "moment_range_Am2": dataset.design.moment_range_Am2,
        }
    initial = CampaignDesign(
        frequencies_hz=tuple(sorted(set(rollers["frequency_hz"].astype(float)))),
        fields_mT=tuple(sorted(set(rollers["field_mT"].astype(float)))),
        n_per_frequency=1,
        **ranges,
    ).sample(seed)
    manifest = dataset.manifest
    interval = manifest.trajectory_interval_s or manifest.settings.sample_interval_s
    settings = dataclasses.replace(manifest.settings, duration_s=duration_s)
    traj = simulate_trajectories(initial, params, settings, trajectory_interval_s=interval)
    states = traj.data[:, :, 2:7] * _STATE_SCALE
    return HeldOut(initial=initial, t_s=traj.t_s, states=states)


def safe_simulate(
    model: MQRSindy, x0: FloatArray, t: FloatArray, *, frequency_hz: float, field_mT: float
) -> FloatArray:
    """:meth:`MQRSindy.simulate`, with a failed integration (a diverging model) as NaN rows
    from the start: its error is then ``inf``, reported as a diverged rollout, and the rest
    of the fit stands."""
    try:
        return model.simulate(x0, t, frequency_hz=frequency_hz, field_mT=field_mT)
    except IntegrationError:
        out = np.full((len(t), len(x0)), np.nan)
        out[0] = x0
        return out


def diverged_note(errors: FloatArray, what: str) -> str | None:
    """A warning when rollouts diverged (error ``inf``), else None."""
    bad = int(np.sum(~np.isfinite(errors)))
    if bad == 0:
        return None
    return (
        f"{bad} of {len(errors)} rollouts of the recovered equations ({what}) diverged (blew "
        "up or could not be integrated): their errors are infinite (null in sindy.json); the "
        "equations and the estimates stand"
    )


def rollout_errors(
    model: MQRSindy, held_out: HeldOut, coef: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Integrate the model from each held-out initial state and compare with the simulator.

    Parameters
    ----------
    model : MQRSindy
        A fitted model.
    held_out : HeldOut
    coef : ndarray, shape (5, n_features), optional
        Coefficients to use instead of ``model.coef_`` (e.g. the truth, for the error floor).

    Returns
    -------
    errors : ndarray, shape (K,)
        :func:`~mqr_discover.sindy._metrics.trajectory_rel_error` per roller, each state variable
        scaled by its training standard deviation; ``inf`` where the model blew up.
    predictions : ndarray, shape (K, S, 5)
    """
    if coef is not None:
        model = copy.copy(model)
        model.coef_ = coef
    ic = held_out.initial
    preds = np.empty_like(held_out.states)
    errors = np.empty(len(ic))
    for k in range(len(ic)):
        preds[k] = safe_simulate(
            model,
            held_out.states[k, 0],
            held_out.t_s,
            frequency_hz=float(ic.frequency_hz[k]),
            field_mT=float(ic.field_mT[k]),
        )
        errors[k] = trajectory_rel_error(preds[k], held_out.states[k], model.state_scale_)
    return errors, preds


@dataclass(frozen=True, eq=False)
class DataRollouts:
    """Rollouts of the model against trajectories of the data themselves (one per block).

    Attributes
    ----------
    roller_ids : list of int
    t_s : list of ndarray
    states, predictions : list of ndarray, each (S, 5)
    errors : ndarray, shape (K,)
    duration_s : float
    """

    roller_ids: list[int]
    t_s: list[FloatArray]
    states: list[FloatArray]
    predictions: list[FloatArray]
    errors: FloatArray
    duration_s: float


def data_rollouts(
    model: MQRSindy, data: SindyData, rng: np.random.Generator, *, duration_s: float = 1.0
) -> DataRollouts:
    """Integrate the model from the first sample of one trajectory per (field, frequency)
    block, drawn with ``rng``, over ``duration_s`` (or the trajectory), in the documented
    rotating field, and compare with the trajectory as given (before any added noise).

    These trajectories were among those fitted: the error measures how well the recovered
    equations reproduce the data, not a prediction for new rollers.
    """
    by_block: dict[tuple[float, float], list[int]] = {}
    for k, key in enumerate(zip(data.field_mT.tolist(), data.frequency_hz.tolist(), strict=True)):
        by_block.setdefault(key, []).append(k)
    picks = [int(rng.choice(ks)) for _, ks in sorted(by_block.items())]
    ids, ts, states, preds, errors = [], [], [], [], []
    for k in picks:
        t = data.t[k]
        keep = t <= t[0] + duration_s + 1e-9
        tk, ref = t[keep], data.z[k][keep, :5]
        pred = safe_simulate(
            model,
            ref[0],
            tk,
            frequency_hz=float(data.frequency_hz[k]),
            field_mT=float(data.field_mT[k]),
        )
        ids.append(data.roller_ids[k])
        ts.append(tk)
        states.append(ref)
        preds.append(pred)
        errors.append(trajectory_rel_error(pred, ref, model.state_scale_))
    return DataRollouts(ids, ts, states, preds, np.asarray(errors), duration_s)
