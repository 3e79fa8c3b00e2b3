"""What the paper reports of its simulation campaign: ``mqr_discover/data/paper_reported.json``,
each figure with the sentence of the paper it comes from."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from importlib import resources
from typing import Any

from reference_model import PAM2_PER_AM2, InputError

from .._io import read_json

#: The paper's reported figures, shipped inside the package.
PAPER_FILE = "paper_reported.json"


@dataclass(frozen=True)
class PaperReported:
    """What the paper reports of its simulation campaign (``PAPER_FILE``).

    Attributes
    ----------
    n_anomalous, n_simulated : int
        Anomalous rollers and rollers simulated in the whole campaign.
    peak_frequency_hz : float
        Frequency of the highest anomalous rate [Hz].
    peak_n_anomalous, peak_n_simulated : int
        Anomalous rollers at the peak (approximate in the paper) and rollers per frequency.
    frequency_range_hz : tuple of float
        Frequencies over which anomalies are reported [Hz].
    elevation_threshold_deg : float
        the absolute elevation above which anomalies are likelier [deg].
    elevation_fold_range : tuple of float
        How many times likelier, depending on the orientation (read off the Fig. 4(d) map).
    speed_trend, direction_trend : str
        ``rises`` / ``flat``: the anomalous rate against v0 and against ψ.
    moment_range_pAm2 : tuple of float
        ‖m0‖ range where anomalies are most likely [pA m²].
    sources : dict
        Statement -> where the paper says it.
    """

    n_anomalous: int
    n_simulated: int
    peak_frequency_hz: float
    peak_n_anomalous: int
    peak_n_simulated: int
    frequency_range_hz: tuple[float, float]
    elevation_threshold_deg: float
    elevation_fold_range: tuple[float, float]
    speed_trend: str
    direction_trend: str
    moment_range_pAm2: tuple[float, float]
    sources: dict[str, str]


def load_paper_reported(path: str | os.PathLike[str] | None = None) -> PaperReported:
    """Read the paper's figures (default: the copy inside the package).

    Raises
    ------
    InputError
        If the file is unreadable or lacks a figure.
    """
    if path is None:
        d = json.loads((resources.files("mqr_discover") / "data" / PAPER_FILE).read_text("utf-8"))
    else:
        d = read_json(path, what="paper figures")
    try:
        return PaperReported(
            n_anomalous=int(d["overall"]["n_anomalous"]),
            n_simulated=int(d["overall"]["n_simulated"]),
            peak_frequency_hz=float(d["peak"]["frequency_hz"]),
            peak_n_anomalous=int(d["peak"]["n_anomalous"]),
            peak_n_simulated=int(d["peak"]["n_simulated"]),
            frequency_range_hz=_pair(d["all_frequencies"]["frequency_range_hz"]),
            elevation_threshold_deg=float(d["elevation"]["threshold_deg"]),
            elevation_fold_range=_pair(d["elevation"]["fold_range"]),
            speed_trend=str(d["speed"]["trend"]),
            direction_trend=str(d["direction"]["trend"]),
            moment_range_pAm2=_pair([float(x) * PAM2_PER_AM2 for x in d["moment"]["range_Am2"]]),
            sources={k: str(v["source"]) for k, v in d.items() if isinstance(v, dict)},
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path or PAPER_FILE}: malformed paper figures ({exc!r})") from exc


def _pair(v: Any) -> tuple[float, float]:
    a, b = (float(x) for x in v)
    return a, b
