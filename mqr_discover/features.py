"""Features of a roller, shared by the anomaly model and ``explain``: the six raw features of
the paper's Fig. 4 in natural units, and three dimensionless groups.

Natural units (Hz, pA m², degrees, µm/s) matter for trees: scikit-learn's splitters ignore
feature differences below 1e-7, so a moment in A m² (about 1e-11) would be a constant to them;
every feature here is of order 0.1–1000 instead.

- ``FEATURES`` (``raw``): ``frequency_hz``, ``m0_norm_pAm2``, ``m0_elevation_deg``,
  ``m0_azimuth_deg``, ``v0_um_s``, ``psi_deg``; plus ``FIELD_FEATURE`` ``field_mT`` when a
  campaign varies B0.
- ``GROUP_FEATURES`` (``groups``): Π_ω = ω / (√(μ_r μ_⊥) ‖m0‖ B0), Π_v = μ_r v0 / (μ_t a ω)
  and sin² elevation (:func:`dimensionless_groups`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from reference_model import (
    MT_PER_T,
    PAM2_PER_AM2,
    PARAMETER_SYMBOLS,
    UM_PER_M,
    InitialConditions,
    InputError,
    Label,
    RollerParameters,
    moment_angles,
    wrap_degrees,
)

if TYPE_CHECKING:  # pandas loads when a table is built, not with the command line's settings
    import pandas as pd

__all__ = [
    "FEATURES",
    "FEATURE_LABELS",
    "FEATURE_SETS",
    "FEATURE_SYMBOLS",
    "FIELD_FEATURE",
    "GROUP_FEATURES",
    "MOBILITY_CANDIDATES",
    "MOBILITY_SYMBOLS",
    "NEGATIVE",
    "PI_OMEGA_MOBILITY",
    "POSITIVE",
    "STRAIGHT",
    "Feature",
    "dimensionless_groups",
    "feature_names",
    "features_from_initial",
    "features_from_rollers",
    "mobility_symbol",
    "mobility_value",
]


@dataclass(frozen=True)
class Feature:
    """One input of a model.

    Attributes
    ----------
    name : str
        Column name, with its unit suffix.
    label : str
        Axis label for figures, with the unit.
    symbol : str
        Short symbol for formulas (``Π_ω``), or the name.
    """

    name: str
    label: str
    symbol: str = ""


#: The six features of the paper's Fig. 4, in this order.
FEATURES: tuple[Feature, ...] = (
    Feature("frequency_hz", "field frequency f [Hz]", "f"),
    Feature("m0_norm_pAm2", "moment magnitude |m0| [pA m²]", "|m0|"),
    Feature("m0_elevation_deg", "moment elevation [deg]", "el"),
    Feature("m0_azimuth_deg", "moment azimuth (from B at t = 0) [deg]", "az"),
    Feature("v0_um_s", "initial speed v0 [µm/s]", "v0"),
    Feature("psi_deg", "initial velocity direction ψ [deg]", "ψ"),
)
#: Added when the training campaign varies the field magnitude B0.
FIELD_FEATURE = Feature("field_mT", "field magnitude B0 [mT]", "B0")

#: The three dimensionless groups (``--features groups``): the field frequency over the rate at
#: which the moment can follow the field, the rolling rate over the field frequency, and
#: sin² elevation.
GROUP_FEATURES: tuple[Feature, ...] = (
    Feature("pi_omega", "Π_ω = ω / (√(μ_r μ_⊥) |m0| B0)", "Π_ω"),
    Feature("pi_v", "Π_v = μ_r v0 / (μ_t a ω)", "Π_v"),
    Feature("sin2_elevation", "sin² of the moment elevation", "sin²(el)"),
)
#: Feature sets of the anomaly model.
FEATURE_SETS = ("raw", "groups")

#: Every feature by name: its axis label and its symbol.
FEATURE_LABELS = {f.name: f.label for f in (*FEATURES, FIELD_FEATURE, *GROUP_FEATURES)}
FEATURE_SYMBOLS = {f.name: f.symbol or f.name for f in (*FEATURES, FIELD_FEATURE, *GROUP_FEATURES)}

#: How the three mobilities of :class:`~reference_model.RollerParameters` are written (from
#: ``PARAMETER_SYMBOLS``).
MOBILITY_SYMBOLS = {k: PARAMETER_SYMBOLS[k] for k in ("mu_r", "mu_perp", "mu_t")}

#: The mobilities Π_ω could be built with: each of RollerParameters' three, and the geometric
#: mean of each pair.
MOBILITY_CANDIDATES = (
    "mu_r",
    "mu_perp",
    "mu_t",
    "sqrt(mu_r*mu_perp)",
    "sqrt(mu_r*mu_t)",
    "sqrt(mu_perp*mu_t)",
)
#: The mobility in Π_ω: the candidate that collapses the anomalous rate of campaigns with
#: unequal mobilities best (measured by ``bench/explain.py`` with ``mqr-discover explain``).
PI_OMEGA_MOBILITY = "sqrt(mu_r*mu_perp)"

#: Labels of the binary task; ``straight`` rollers are kept out of it.
POSITIVE, NEGATIVE, STRAIGHT = Label.ANOMALOUS.text, Label.REGULAR.text, Label.STRAIGHT.text


def mobility_value(params: RollerParameters, mobility: str) -> float:
    """The value [1/(N m s)] of a ``MOBILITY_CANDIDATES`` entry for ``params``.

    Raises
    ------
    InputError
        For a name that is not a candidate.
    """
    if mobility not in MOBILITY_CANDIDATES:
        raise InputError(f"mobility must be one of {', '.join(MOBILITY_CANDIDATES)}")
    if mobility.startswith("sqrt("):
        a, b = mobility[5:-1].split("*")
        return float(np.sqrt(getattr(params, a) * getattr(params, b)))
    return float(getattr(params, mobility))


def mobility_symbol(mobility: str) -> str:
    """``sqrt(mu_r*mu_perp)`` -> ``√(μ_r μ_⊥)``, ``mu_t`` -> ``μ_t``."""
    if mobility.startswith("sqrt("):
        a, b = mobility[5:-1].split("*")
        return f"√({MOBILITY_SYMBOLS[a]} {MOBILITY_SYMBOLS[b]})"
    return MOBILITY_SYMBOLS.get(mobility, mobility)


def dimensionless_groups(
    rollers: pd.DataFrame, params: RollerParameters, mobility: str = PI_OMEGA_MOBILITY
) -> pd.DataFrame:
    """The dimensionless groups of each roller, from the parameters it was simulated with.

    Parameters
    ----------
    rollers : DataFrame
        With ``frequency_hz, field_mT, m0_norm_Am2, m0_elevation_deg, v0_um_s``.
    params : RollerParameters
        Radius a [m] and mobilities [1/(N m s)].
    mobility : str
        Which mobility goes into Π_ω (one of ``MOBILITY_CANDIDATES``).

    Returns
    -------
    DataFrame
        float64 columns ``pi_omega`` = ω / (μ ‖m0‖ B0), ``pi_v`` = c v0 / ω with the rolling
        rate per speed c = μ_r / (a μ_t) (v0 / (a ω) when μ_r = μ_t), and ``sin2_elevation``,
        with ω = 2π f; index as ``rollers``. A zero moment gives Π_ω = inf.
    """
    import pandas as pd

    omega = 2.0 * np.pi * rollers["frequency_hz"].to_numpy(np.float64)
    c = params.mu_r / (params.radius_m * params.mu_t)  # rolling rate per speed [1/m]
    rate = (
        mobility_value(params, mobility)
        * rollers["m0_norm_Am2"].to_numpy(np.float64)
        * rollers["field_mT"].to_numpy(np.float64)
        / MT_PER_T
    )
    with np.errstate(divide="ignore"):
        pi_omega = omega / rate
    return pd.DataFrame(
        {
            "pi_omega": pi_omega,
            "pi_v": c * rollers["v0_um_s"].to_numpy(np.float64) / UM_PER_M / omega,
            "sin2_elevation": np.sin(np.radians(rollers["m0_elevation_deg"].to_numpy())) ** 2,
        },
        index=rollers.index,
    )


def feature_names(rollers: pd.DataFrame, features: str = "raw") -> list[str]:
    """The feature columns for a training campaign.

    ``raw``: the six features of the paper's Fig. 4, plus ``field_mT`` when the campaign has
    more than one B0 (a model trained at one B0 cannot know how B0 acts, and says so at
    prediction time instead). ``groups``: the three dimensionless groups, which carry B0
    through Π_ω.

    Raises
    ------
    InputError
        For a feature set that is not one of ``FEATURE_SETS``.
    """
    if features not in FEATURE_SETS:
        raise InputError(f"features must be one of {', '.join(FEATURE_SETS)}, not {features!r}")
    if features == "groups":
        return [f.name for f in GROUP_FEATURES]
    names = [f.name for f in FEATURES]
    if rollers["field_mT"].nunique() > 1:
        names.append(FIELD_FEATURE.name)
    return names


def features_from_rollers(
    rollers: pd.DataFrame,
    names: list[str] | None = None,
    params: RollerParameters | None = None,
) -> pd.DataFrame:
    """Feature table of a ``rollers.parquet`` frame (ψ wrapped to [0°, 360°)).

    Parameters
    ----------
    rollers : DataFrame
        With ``frequency_hz, field_mT, m0_norm_Am2, m0_elevation_deg, m0_azimuth_deg, v0_um_s,
        psi_deg``.
    names : list of str, optional
        Columns to return (default: :func:`feature_names` of ``rollers``).
    params : RollerParameters, optional
        The parameters the rollers were simulated with; needed for the group features.

    Returns
    -------
    DataFrame
        float64 columns ``names``, index as ``rollers``.
    """
    import pandas as pd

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
    names = names if names is not None else feature_names(rollers)
    if any(f.name in names for f in GROUP_FEATURES):
        if params is None:
            raise ValueError("the group features need the rollers' parameters")
        table = table.join(dimensionless_groups(rollers, params))
    return table[names]


def features_from_initial(
    initial: InitialConditions, names: list[str], params: RollerParameters | None = None
) -> pd.DataFrame:
    """Feature table of initial conditions, with the conventions of ``rollers.parquet``
    (:func:`reference_model.moment_angles`)."""
    import pandas as pd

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
    return features_from_rollers(rollers, names, params)
