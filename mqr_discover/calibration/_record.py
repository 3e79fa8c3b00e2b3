"""Reading a ``calibration.json`` back (:func:`load_calibration`)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from reference_model import InputError, RollerParameters

from .._inputs import read_parameters
from .._io import read_json
from ._result import CALIBRATION_FILE


@dataclass(frozen=True)
class CalibrationRecord:
    """The headline of a ``calibration.json``, as :func:`load_calibration` reads it.

    Attributes
    ----------
    path : Path
    parameters : RollerParameters
        Calibrated parameters (SI).
    frequencies_hz : tuple of float
    anomalous, anomalous_fine : tuple of float
        Anomalous fraction per frequency on the check's fresh rollers, at dt and dt/k.
    overall_anomalous : float
    peak_frequency_hz : float
    converged : bool
    max_relative_change : float
    determined, undetermined : tuple of str
        Names of the parameter combinations the target does / does not pin down.
    wall_time_s : float
    """

    path: Path
    parameters: RollerParameters
    frequencies_hz: tuple[float, ...]
    anomalous: tuple[float, ...]
    anomalous_fine: tuple[float, ...]
    overall_anomalous: float
    peak_frequency_hz: float
    converged: bool
    max_relative_change: float
    determined: tuple[str, ...]
    undetermined: tuple[str, ...]
    wall_time_s: float


def load_calibration(path: str | os.PathLike[str]) -> CalibrationRecord:
    """Read a ``calibration.json`` (or the directory holding one).

    Raises
    ------
    InputError
        For a missing or malformed file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / CALIBRATION_FILE
    params = read_parameters(path)
    payload = read_json(path, what="calibration file")
    try:
        chk, ident = payload["check"], payload["identifiability"]
        return CalibrationRecord(
            path=path,
            parameters=params,
            frequencies_hz=tuple(chk["frequencies_hz"]),
            anomalous=tuple(chk["anomalous"]),
            anomalous_fine=tuple(chk["anomalous_fine"]),
            overall_anomalous=float(chk["overall_anomalous"]),
            peak_frequency_hz=float(chk["peak_frequency_hz"]),
            converged=bool(chk["converged"]),
            max_relative_change=float(chk["max_relative_change"] or math.nan),
            determined=tuple(ident["determined"]),
            undetermined=tuple(ident["undetermined"]),
            wall_time_s=float(payload["wall_time_s"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path} is not a calibration.json: {exc}") from exc
