"""Text and JSON pieces of a calibration's outputs (pure functions of data)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._profile import Profile


def profile_json(p: Profile, names: tuple[str, ...]) -> dict[str, Any]:
    """One profile or slice as it is written in ``calibration.json`` (values in SI)."""
    out: dict[str, Any] = {
        "name": p.name,
        "kind": p.kind,
        "t_ln": p.t,
        "objective": p.objective,
        "deviance": p.deviance,
        "x": [dict(zip(names, np.exp(x).tolist(), strict=True)) for x in p.x],
        "bounded": p.bounded,
    }
    if p.kind == "profile":
        out["values"] = np.exp(p.t).tolist()
        out["interval"] = np.exp(p.interval).tolist()
    else:
        out["interval_ln"] = p.interval
    return out


def freq_text(freqs: tuple[float, ...]) -> str:
    """``1.5 Hz`` for one frequency, ``10 frequencies pooled`` for several."""
    return f"{freqs[0]:g} Hz" if len(freqs) == 1 else f"{len(freqs)} frequencies pooled"
