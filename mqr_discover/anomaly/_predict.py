"""A trained anomaly model, as loaded from ``model.skops``, and prediction for given rollers."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TypeAlias

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from sklearn.model_selection import FixedThresholdClassifier

from reference_model import (
    MT_PER_T,
    InitialConditions,
    InputError,
    Manifest,
    RollerParameters,
    initial_conditions_from_frame,
)

from .._inputs import read_initial_conditions
from ..features import GROUP_FEATURES, NEGATIVE, POSITIVE, features_from_initial
from ._model import AnomalyForest, forest_of
from ._model_file import load_model

GROUP_NAMES = frozenset(f.name for f in GROUP_FEATURES)

Rollers: TypeAlias = "InitialConditions | pd.DataFrame"


@dataclass(frozen=True, eq=False)
class AnomalyModel:
    """A trained classifier with what it needs to predict for new rollers.

    Attributes
    ----------
    estimator : FixedThresholdClassifier
        The fitted forest with its decision threshold (scikit-learn's wrapper); takes the
        feature table of ``features``. ``forest`` is the forest inside it.
    features : list of str
        Its feature columns (natural units), in order.
    training_domain : dict of str to [float, float]
        Range of each feature (and ``field_mT``) over the training rows.
    training_manifest : Manifest
        The manifest of the dataset it was trained on (parameters, settings, design).
    """

    estimator: FixedThresholdClassifier
    features: list[str]
    training_domain: dict[str, list[float]]
    training_manifest: Manifest

    @property
    def features_kind(self) -> str:
        """``groups`` if the model uses the dimensionless groups, else ``raw``."""
        return "groups" if any(n in GROUP_NAMES for n in self.features) else "raw"

    @property
    def threshold(self) -> float:
        """Decision threshold on ``p_anomalous`` chosen at training."""
        return float(self.estimator.threshold)

    @property
    def forest(self) -> AnomalyForest:
        """The fitted forest (its ``predict_proba`` gives the rates)."""
        return forest_of(self.estimator)

    def initial_conditions(self, rollers: Rollers, *, where: str = "rollers") -> InitialConditions:
        """``rollers`` as validated initial conditions (field defaults to the training one)."""
        if isinstance(rollers, InitialConditions):
            return rollers
        if not isinstance(rollers, pd.DataFrame):
            raise TypeError(
                f"rollers must be a DataFrame or InitialConditions, got {type(rollers).__name__}"
            )
        return initial_conditions_from_frame(rollers, self._params(), where=where)

    def _params(self) -> RollerParameters:
        params = self.training_manifest.params
        if params.field_T is None and len(self.training_manifest.fields_mT) == 1:
            return params.replace(field_T=self.training_manifest.fields_mT[0] / MT_PER_T)
        return params

    def feature_table(self, rollers: Rollers) -> pd.DataFrame:
        """The estimator's input for ``rollers``."""
        return features_from_initial(
            self.initial_conditions(rollers), self.features, self.training_manifest.params
        )

    def predict_proba(self, rollers: Rollers) -> NDArray[np.float64]:
        """Class probabilities, shape (N, 2): column 1 is ``p_anomalous``.

        Parameters
        ----------
        rollers : DataFrame or InitialConditions
            A table with the initial-conditions columns (``frequency_hz, m0_x_Am2, m0_y_Am2,
            m0_z_Am2, v0_um_s, psi_deg``, optional ``roller_id``, ``field_mT``), e.g. a
            ``rollers.parquet`` table, or the object itself.
        """
        proba: NDArray[np.float64] = self.estimator.predict_proba(self.feature_table(rollers))
        return proba

    def predict(self, rollers: Rollers) -> NDArray[np.str_]:
        """``anomalous`` where ``p_anomalous`` reaches ``threshold``, else ``regular``."""
        flagged = self.estimator.predict(self.feature_table(rollers)) == 1
        return np.where(flagged, POSITIVE, NEGATIVE)

    def outside_domain(self, initial: InitialConditions) -> list[str]:
        """Human-readable notes on rollers outside the training campaign's range."""
        X = features_from_initial(initial, self.features, self.training_manifest.params)
        notes = []
        for name in X.columns:
            if name.endswith("_deg"):
                continue  # angles cover their whole range by construction
            lo, hi = self.training_domain[name]
            tol = 1e-9 * max(abs(lo), abs(hi), 1.0)
            n = int(((X[name] < lo - tol) | (X[name] > hi + tol)).sum())
            if n:
                notes.append(
                    f"{n} roller(s) with {name} outside the training range [{lo:g}, {hi:g}]"
                )
        if "field_mT" not in X.columns and self.features_kind == "raw":  # groups carry B0
            lo, _ = self.training_domain["field_mT"]
            n = int((np.abs(initial.field_mT - lo) > 1e-9 * max(abs(lo), 1.0)).sum())
            if n:
                notes.append(
                    f"{n} roller(s) with field_mT != {lo:g}, the only field the model was "
                    "trained at: its prediction ignores B0"
                )
        return notes


def load_anomaly_model(path: str | os.PathLike[str]) -> AnomalyModel:
    """Read ``model.skops`` written by ``predict-anomaly --data`` / :meth:`AnomalyFit.save`.

    The file is opened with skops, trusting only the types such a file contains; anything
    else is refused before it is loaded.

    Raises
    ------
    InputError
        Missing, damaged or foreign model file.
    """
    bundle = load_model(path)
    try:
        manifest = Manifest.from_dict(bundle["training_manifest"], f"{path} (training manifest)")
        return AnomalyModel(
            estimator=bundle["estimator"],
            features=[str(n) for n in bundle["features"]],
            training_domain={
                k: [float(a), float(b)] for k, (a, b) in bundle["training_domain"].items()
            },
            training_manifest=manifest,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path} is not a complete anomaly model: {exc}") from exc


def predict_anomaly(
    model: AnomalyModel | str | os.PathLike[str],
    rollers: Rollers | str | os.PathLike[str],
) -> pd.DataFrame:
    """Probability of anomalous motion for given rollers.

    Parameters
    ----------
    model : AnomalyModel or path
        A loaded model, or ``model.skops``.
    rollers : DataFrame, InitialConditions or path
        The rollers (see :meth:`AnomalyModel.predict_proba`), or a CSV / Parquet file of them
        (optional ``field_mT`` defaults to the training field).

    Returns
    -------
    DataFrame
        One row per input roller, in input order: ``roller_id``, ``p_anomalous`` (probability
        of anomalous motion given that the roller is not straight), ``predicted_label``
        (``anomalous`` if ``p_anomalous`` reaches the model's threshold, else ``regular``).

    Raises
    ------
    InputError
        Unknown or damaged model file; missing columns, NaN or out-of-range values in the input.

    Warns
    -----
    UserWarning
        For rollers outside the range of the training campaign (the forest extrapolates flat).
    """
    model = model if isinstance(model, AnomalyModel) else load_anomaly_model(model)
    where = "rollers"
    if isinstance(rollers, str | os.PathLike):
        where = str(rollers)
        initial = read_initial_conditions(Path(rollers), model._params())
    else:
        initial = model.initial_conditions(rollers)
    for note in model.outside_domain(initial):
        warnings.warn(f"{where}: {note}", UserWarning, stacklevel=2)
    X = model.feature_table(initial)
    p = model.estimator.predict_proba(X)[:, 1]
    return pd.DataFrame(
        {
            "roller_id": initial.roller_id,
            "p_anomalous": p,
            "predicted_label": np.where(model.estimator.predict(X) == 1, POSITIVE, NEGATIVE),
        }
    )
