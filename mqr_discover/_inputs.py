"""The files a user gives to describe rollers and parameters: a parameter file
(``--parameters``) and an initial-conditions table (``--initial-conditions``)."""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import pandas as pd

from reference_model import (
    MOBILITIES,
    InitialConditions,
    InputError,
    RollerParameters,
    initial_conditions_from_frame,
    unit_slip,
)

from ._io import read_json, read_table

#: What a parameter file must state (``field_T`` is optional).
REQUIRED_PARAMETERS = ("radius_m", *MOBILITIES)


def read_parameters(path: str | os.PathLike[str]) -> RollerParameters:
    """Model parameters from a JSON file with a ``"parameters"`` object in SI units.

    A dataset's ``manifest.json`` and ``mqr-discover calibrate``'s ``calibration.json`` both
    have one; so does a hand-written ``{"parameters": {...}}``, which must state each of
    ``REQUIRED_PARAMETERS`` (none is defaulted: a missing one is refused by name);
    ``field_T`` may be left out or ``null`` (each roller's own field).

    Raises
    ------
    InputError
        For a missing, unreadable or unbounded file (see ``mqr_discover._io.read_json``),
        no ``parameters`` object, an unknown field, a value out of range, a missing one, or a
        field or radius outside the plausible (:func:`~reference_model.unit_slip`, which names
        the unit likely typed instead).
    """
    payload = read_json(path, what="parameter file")
    values = payload.get("parameters") if isinstance(payload, dict) else None
    if not isinstance(values, dict):
        raise InputError(f"{path} has no 'parameters' object")
    known = {f.name for f in dataclasses.fields(RollerParameters)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise InputError(
            f"{path}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})"
        )
    bad = [
        k
        for k, v in values.items()
        if isinstance(v, bool) or not (isinstance(v, int | float) or (k == "field_T" and v is None))
    ]
    if bad:
        raise InputError(f"{path}: parameter(s) {', '.join(bad)} must be numbers")
    cleaned: dict[str, Any] = {k: None if v is None else float(v) for k, v in values.items()}
    try:
        params = RollerParameters(**cleaned)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from exc
    missing = [k for k in REQUIRED_PARAMETERS if k not in values]
    if missing:
        raise InputError(
            f"{path}: 'parameters' lacks {', '.join(missing)} (state each of "
            f"{', '.join(REQUIRED_PARAMETERS)} in SI; none is defaulted)"
        )
    for name in ("field_T", "radius_m"):
        value = getattr(params, name)
        slip = None if value is None else unit_slip(name, value)
        if slip is not None:
            raise InputError(f"{path}: {slip}")
    return params


def read_initial_conditions(
    path: str | os.PathLike[str], params: RollerParameters | None = None
) -> InitialConditions:
    """Read rollers to simulate from a CSV or Parquet file.

    Required columns are :data:`reference_model.INITIAL_CONDITION_COLUMNS`; ``roller_id``
    (default 0 … N-1) and ``field_mT`` (default :attr:`~reference_model.RollerParameters.default_field_mT`) are
    optional. Extra columns are ignored, so a ``rollers.parquet`` can be re-simulated as it is.

    Raises
    ------
    InputError
        For an unreadable file, a missing column or a non-finite or out-of-range value.
    """
    frame: pd.DataFrame = read_table(path, what="initial-conditions file")
    return initial_conditions_from_frame(frame, params, where=str(path))
