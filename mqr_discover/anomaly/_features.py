"""Features of the anomaly classifier, in natural units (frequency, pA m², degrees, µm/s).

scikit-learn's tree splitters ignore feature differences below 1e-7, so a moment in A m² (about
1e-11) would be a constant to them; every feature here is of order 0.1–1000 instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from reference_model import PAM2_PER_AM2, InitialConditions, moment_angles, wrap_degrees


@dataclass(frozen=True)
class Feature:
    """One input of the classifier.

    Attributes
    ----------
    name : str
        Column name, with its unit suffix.
    label : str
        Axis label for figures, with the unit.
    """

    name: str
    label: str


#: The six features of the paper's Fig. 4, in this order.
FEATURES: tuple[Feature, ...] = (
    Feature("frequency_hz", "field frequency f [Hz]"),
    Feature("m0_norm_pAm2", "moment magnitude |m0| [pA m²]"),
    Feature("m0_elevation_deg", "moment elevation [deg]"),
    Feature("m0_azimuth_deg", "moment azimuth (from B at t = 0) [deg]"),
    Feature("v0_um_s", "initial speed v0 [µm/s]"),
    Feature("psi_deg", "initial velocity direction ψ [deg]"),
)
#: Added when the training campaign varies the field magnitude B0.
FIELD_FEATURE = Feature("field_mT", "field magnitude B0 [mT]")

FEATURE_LABELS = {f.name: f.label for f in (*FEATURES, FIELD_FEATURE)}

#: Labels of the binary task; ``straight`` rollers are kept out of it.
POSITIVE, NEGATIVE, STRAIGHT = "anomalous", "regular", "straight"


def feature_names(rollers: pd.DataFrame) -> list[str]:
    """The feature columns for a training campaign.

    The six features of the paper's Fig. 4, plus ``field_mT`` when the campaign has more than one B0 (a
    model trained at one B0 cannot know how B0 acts, and says so at prediction time instead).
    """
    names = [f.name for f in FEATURES]
    if rollers["field_mT"].nunique() > 1:
        names.append(FIELD_FEATURE.name)
    return names


def features_from_rollers(rollers: pd.DataFrame, names: list[str] | None = None) -> pd.DataFrame:
    """Feature table of a ``rollers.parquet`` frame (ψ wrapped to [0°, 360°)).

    Parameters
    ----------
    rollers : DataFrame
        With ``frequency_hz, field_mT, m0_norm_Am2, m0_elevation_deg, m0_azimuth_deg, v0_um_s,
        psi_deg``.
    names : list of str, optional
        Columns to return (default: :func:`feature_names` of ``rollers``).

    Returns
    -------
    DataFrame
        float64 columns ``names``, index as ``rollers``.
    """
    table = pd.DataFrame(
        {
            "frequency_hz": rollers["frequency_hz"].to_numpy(np.float64),
            "m0_norm_pAm2": rollers["m0_norm_Am2"].to_numpy(np.float64) * PAM2_PER_AM2,
            "m0_elevation_deg": rollers["m0_elevation_deg"].to_numpy(np.float64),
            "m0_azimuth_deg": rollers["m0_azimuth_deg"].to_numpy(np.float64),
            "v0_um_s": rollers["v0_um_s"].to_numpy(np.float64),
            "psi_deg": wrap_degrees(rollers["psi_deg"].to_numpy(np.float64)),
            "field_mT": rollers["field_mT"].to_numpy(np.float64),
        },
        index=rollers.index,
    )
    return table[names if names is not None else feature_names(rollers)]


def features_from_initial(initial: InitialConditions, names: list[str]) -> pd.DataFrame:
    """Feature table of initial conditions, with the conventions of ``rollers.parquet``
    (:func:`reference_model.moment_angles`)."""
    norm, elevation, azimuth = moment_angles(initial.m0_Am2)
    rollers = pd.DataFrame(
        {
            "frequency_hz": initial.frequency_hz,
            "field_mT": initial.field_mT,
            "m0_norm_Am2": norm,
            "m0_elevation_deg": elevation,
            "m0_azimuth_deg": azimuth,
            "v0_um_s": initial.v0_um_s,
            "psi_deg": initial.psi_deg,
        }
    )
    return features_from_rollers(rollers, names)
