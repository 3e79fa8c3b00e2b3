"""The file contract in one place: schema version, column names, units and scale factors.

Files use explicit unit suffixes (``_um``, ``_um_s``, ``_s``, ``_hz``, ``_mT``, ``_Am2``,
``_deg``); the simulation works in SI; equation discovery and machine learning work in scaled
"natural" units (µm, s, pA m² = 1e-12 A m², mT), in which the model's coefficients are of order
0.01–1 and scikit-learn's tree splitters (which ignore feature differences below 1e-7) see the
moment at all. Every conversion between these units in the code base uses the factors below.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Version of the dataset directory layout (``manifest.json``, ``rollers.parquet``,
#: ``trajectories.parquet``); readers refuse versions they do not know.
SCHEMA_VERSION = 1
SUPPORTED_SCHEMA_VERSIONS: tuple[int, ...] = (1,)

# Unit factors: multiply a value in the first unit to get it in the second.
UM_PER_M = 1e6
"""Micrometres per metre (also µm/s per m/s)."""
MT_PER_T = 1e3
"""Millitesla per tesla (also mT/s per T/s)."""
PAM2_PER_AM2 = 1e12
"""Pico-ampere square metres (pA m², "pAm2") per A m²."""

#: Roller ids read from a file, and particle ids of a tracks table, must be integers of at most
#: this size (2^53): larger ones do not survive a float column exactly. The one id rule of
#: every table, so that ``tracks.parquet`` is always a valid initial-conditions file.
MAX_ROLLER_ID = 2**53

#: Columns an initial-conditions file must have; ``roller_id`` and ``field_mT`` are optional.
INITIAL_CONDITION_COLUMNS: tuple[str, ...] = (
    "frequency_hz",
    "m0_x_Am2",
    "m0_y_Am2",
    "m0_z_Am2",
    "v0_um_s",
    "psi_deg",
)

#: Columns of ``rollers.parquet``, one row per roller, with their units.
ROLLER_COLUMNS: dict[str, str] = {
    "roller_id": "identifier (int64)",
    "frequency_hz": "field frequency f [Hz]",
    "field_mT": "field magnitude B0 [mT]",
    "m0_x_Am2": "initial moment, x [A m^2]",
    "m0_y_Am2": "initial moment, y [A m^2]",
    "m0_z_Am2": "initial moment, z [A m^2]",
    "m0_norm_Am2": "|m0| [A m^2]",
    "m0_elevation_deg": "asin(m_z / |m0|) [deg]",
    "m0_azimuth_deg": "atan2(m_y, m_x), from the field's direction at t = 0 [deg]",
    "v0_um_s": "initial speed |v_e| [um/s]",
    "psi_deg": "initial direction of v_e, counter-clockwise from +x [deg]",
    "mean_turning_deg": "mean signed turning angle between label samples [deg], > 0 is CCW",
    "label": "regular | anomalous | straight",
    "mean_speed_um_s": "mean speed over the label samples [um/s]",
}

#: Further columns of ``rollers.parquet`` that ``generate`` writes (readers do not require
#: them: datasets written before them stay readable).
EXTRA_ROLLER_COLUMNS: dict[str, str] = {
    "m_on_x_Am2": "moment when the electric field comes on (after the pre-alignment), x [A m^2]",
    "m_on_y_Am2": "moment when the electric field comes on, y [A m^2]",
    "m_on_z_Am2": "moment when the electric field comes on, z [A m^2]",
    "mode": "circular | helical | helical-wavy (regular), loop | open-loop | wavy (anomalous), "
    "straight (docs/modes.md)",
    "total_turning_deg": "total signed turning of the velocity, mean_turning_deg x intervals [deg]",
    "drift_fraction": "displacement over the whole field periods / path over them",
    "reversals_per_period": "changes of sign of the curvature per field period",
    "speed_minima": "local minima of the speed (rising again by the stated amplitude)",
    "stops": "speed minima below the stop speed",
    "sharp_turns": "turns of more than 90 deg between consecutive label samples",
}

#: Per-sample quantities of a recorded trajectory: (file column, SI name, factor SI -> file).
#: The SI names are the last axis of :attr:`reference_model.Trajectories.data`, in this order.
TRAJECTORY_QUANTITIES: tuple[tuple[str, str, float], ...] = (
    ("x_um", "x_m", UM_PER_M),
    ("y_um", "y_m", UM_PER_M),
    ("vx_um_s", "vx_m_s", UM_PER_M),
    ("vy_um_s", "vy_m_s", UM_PER_M),
    ("mx_Am2", "mx_Am2", 1.0),
    ("my_Am2", "my_Am2", 1.0),
    ("mz_Am2", "mz_Am2", 1.0),
    ("Bx_mT", "Bx_T", MT_PER_T),
    ("By_mT", "By_T", MT_PER_T),
    ("dBx_mT_s", "dBx_T_s", MT_PER_T),
    ("dBy_mT_s", "dBy_T_s", MT_PER_T),
)

#: Columns of ``trajectories.parquet`` (long format, one row per roller and sample).
TRAJECTORY_FILE_COLUMNS: tuple[str, ...] = (
    "roller_id",
    "t_s",
    *(name for name, _, _ in TRAJECTORY_QUANTITIES),
)

#: SI names of the last axis of :attr:`reference_model.Trajectories.data`.
TRAJECTORY_COLUMNS: tuple[str, ...] = tuple(si for _, si, _ in TRAJECTORY_QUANTITIES)

#: Units of the parameters recorded in ``manifest.json`` (SI).
PARAMETER_UNITS: dict[str, str] = {
    "radius_m": "m",
    "field_T": "T",
    "mu_r": "1/(N m s)",
    "mu_perp": "1/(N m s)",
    "mu_t": "1/(N m s)",
}

#: The symbol of each model parameter in text and figures.
PARAMETER_SYMBOLS: dict[str, str] = {
    "radius_m": "a",
    "field_T": "B0",
    "mu_r": "μ_r",
    "mu_perp": "μ_⊥",
    "mu_t": "μ_t",
}


def moment_angles(
    m0_Am2: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Magnitude, elevation and azimuth of moments.

    Parameters
    ----------
    m0_Am2 : array_like, shape (N, 3)
        Moments [A m²].

    Returns
    -------
    norm : ndarray, shape (N,)
        ‖m‖ [A m²].
    elevation_deg : ndarray, shape (N,)
        asin(m_z / ‖m‖) in [-90°, 90°]; 0 for a zero moment.
    azimuth_deg : ndarray, shape (N,)
        atan2(m_y, m_x) in (-180°, 180°], measured from +x, the field's direction at t = 0.
    """
    m = np.atleast_2d(np.asarray(m0_Am2, dtype=np.float64))
    norm = np.linalg.norm(m, axis=1)
    safe = np.where(norm > 0, norm, 1.0)
    elevation = np.degrees(np.arcsin(np.clip(m[:, 2] / safe, -1.0, 1.0)))
    azimuth = np.degrees(np.arctan2(m[:, 1], m[:, 0]))
    return norm, elevation, azimuth


def wrap_degrees(angle_deg: ArrayLike) -> NDArray[np.float64]:
    """Angles wrapped to [0°, 360°) (the convention of ψ in features and inferred states)."""
    return np.mod(np.asarray(angle_deg, dtype=np.float64), 360.0)
