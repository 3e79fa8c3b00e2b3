"""The pre-aligned moment (the paper's Discussion): the anomalous fraction and the moments'
elevation when the electric field comes on, against the pre-alignment time, and the
Discussion's statement ("anomalous motion is unlikely") as a verdict."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from reference_model import (
    CampaignDesign,
    Label,
    RollerParameters,
    SimulationSettings,
    moment_angles,
    simulate,
)

from .._stats import fraction_interval, two_sample_z
from ..anomaly._verdicts import Part, Verdict
from ._comparison import Z_NOISE

#: The Discussion's statement.
PAPER_PREALIGN = (
    "the magnetic field is switched on prior to the electric field and the rollers have some "
    "time to align their magnetic moment with it; in such cases, anomalous motion is unlikely"
)


def prealign_curve(
    times_s: Sequence[float],
    design: CampaignDesign,
    params: RollerParameters | None = None,
    settings: SimulationSettings | None = None,
    *,
    seed: int = 0,
    n_threads: int | None = None,
) -> pd.DataFrame:
    """The same rollers simulated after each pre-alignment time.

    Parameters
    ----------
    times_s : sequence of float
        Pre-alignment times T [s] (0 is without pre-alignment).
    design : CampaignDesign
        The rollers (drawn once with ``seed``, the same for every T).
    params, settings :
        Model and numerical settings (``settings.prealign_s`` is replaced by each T).
    seed : int
    n_threads : int, optional

    Returns
    -------
    DataFrame
        One row per T: ``prealign_s, n, anomalous, anomalous_pct, anomalous_low_pct,
        anomalous_high_pct`` (Wilson 95 %), ``mean_abs_elevation_on_deg``,
        ``median_abs_elevation_on_deg``, ``in_plane_pct`` (absolute elevation below 10° at E-on).
    """
    initial = design.sample(seed=seed)
    settings = settings or SimulationSettings()
    rows = []
    for t in times_s:
        s = dataclasses.replace(settings, prealign_s=float(t))
        result = simulate(initial, params, s, n_threads=n_threads)
        _, elevation, _ = moment_angles(result.moment_on_Am2)
        k = int(np.sum(result.label == Label.ANOMALOUS))
        n = len(initial)
        low, high = fraction_interval(k, n)
        rows.append(
            {
                "prealign_s": float(t),
                "n": n,
                "anomalous": k,
                "anomalous_pct": 100.0 * k / n,
                "anomalous_low_pct": 100.0 * float(low),
                "anomalous_high_pct": 100.0 * float(high),
                "mean_abs_elevation_on_deg": float(np.mean(np.abs(elevation))),
                "median_abs_elevation_on_deg": float(np.median(np.abs(elevation))),
                "in_plane_pct": 100.0 * float(np.mean(np.abs(elevation) < 10.0)),
            }
        )
    return pd.DataFrame(rows)


def prealign_verdict(curve: pd.DataFrame, *, model: str = "this model") -> dict[str, Any]:
    """The Discussion's statement against :func:`prealign_curve`: ``agrees`` when the
    anomalous fraction after the longest pre-alignment is below the one without it beyond
    sampling noise (score z below -``Z_NOISE``) and at most half of it; ``partly`` when it is
    lower beyond noise but by less; ``differs`` otherwise (no change, or more anomalies).

    Returns
    -------
    dict
        An entry with the schema of ``paper_comparison.json``.
    """
    base = curve.loc[curve["prealign_s"] == 0]
    if base.empty:
        raise ValueError("the curve needs the pre-alignment time 0")
    b, last = base.iloc[0], curve.loc[curve["prealign_s"].idxmax()]
    z = float(two_sample_z(last["anomalous"], last["n"], b["anomalous"], b["n"]))
    head = (
        f"anomalous {b['anomalous_pct']:.2f} % ({b['anomalous_low_pct']:.2f}–"
        f"{b['anomalous_high_pct']:.2f}) without pre-alignment, {last['anomalous_pct']:.2f} % "
        f"({last['anomalous_low_pct']:.2f}–{last['anomalous_high_pct']:.2f}) after "
        f"{last['prealign_s']:g} s (z = {z:+.1f}); mean |elevation| at E-on "
        f"{b['mean_abs_elevation_on_deg']:.1f}° → {last['mean_abs_elevation_on_deg']:.1f}°"
    )
    if z < -Z_NOISE and last["anomalous"] * b["n"] <= 0.5 * b["anomalous"] * last["n"]:
        part = Part("fraction", "agrees", f"{head}: at most half")
    elif z < -Z_NOISE:
        part = Part("fraction", "partly", f"{head}: lower, by less than half")
    else:
        part = Part("fraction", "differs", f"{head}: not lower beyond sampling noise")
    verdict = Verdict.of(part)
    return {
        "model": model,
        "statement": "prealign",
        "label": "anomalous motion unlikely after pre-alignment",
        "paper": PAPER_PREALIGN,
        "status": verdict.status,
        "reason": verdict.reason,
        "reading": "rates",
        "parts": [p.to_dict() for p in verdict.parts],
        "other_reading": None,
        "readings_differ": False,
        "classifier": None,
        "numbers": curve.to_dict(orient="records"),
        "source": "Cenev, Havu & Timonen, Discussion",
        "sampling": {},
        "n_rollers": int(b["n"]),
    }


def plot_prealign(curve: pd.DataFrame, path: str | os.PathLike[str]) -> None:
    """The anomalous fraction (Wilson 95 % intervals) and the mean absolute elevation at E-on
    against the pre-alignment time."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.2))
    a, b = fig.subplots(1, 2)
    t = curve["prealign_s"].to_numpy()
    p = curve["anomalous_pct"].to_numpy()
    err = [p - curve["anomalous_low_pct"].to_numpy(), curve["anomalous_high_pct"].to_numpy() - p]
    a.errorbar(t, p, yerr=err, marker="o", capsize=3)
    a.set_xlabel("pre-alignment T [s]")
    a.set_ylabel("anomalous [%]")
    b.plot(t, curve["mean_abs_elevation_on_deg"], marker="o", label="mean")
    b.plot(t, curve["median_abs_elevation_on_deg"], marker="s", label="median")
    b.set_xlabel("pre-alignment T [s]")
    b.set_ylabel("|elevation| at E-on [deg]")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
