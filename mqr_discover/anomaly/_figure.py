"""The paper's Fig. 4 from the simulation and from the classifier, side by side.

Each panel is a pair of axes: on the left what the paper draws, the count of anomalous rollers
over the whole campaign in equal bins of the quantity; on the right the rate of anomalous motion
among non-straight rollers — simulated (points with their 68 % Wilson interval), the
classifier's partial dependence (line) and its mean predicted probability on the held-out
rollers of each bin (crosses). Panel (d) has three maps over azimuth × elevation: anomalous
counts in cells equal in angle (the paper's map), the simulated rate in equal-area cells, and
the partial dependence.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import PAM2_PER_AM2

from .._stats import fraction_interval
from ..features import FEATURE_LABELS, POSITIVE, STRAIGHT
from ._eval import PartialDependence

SIM_COLOUR, PD_COLOUR, HELD_COLOUR = "tab:red", "tab:blue", "tab:green"
PANELS = "abcdef"


def _binned_rates(
    x: NDArray[np.float64], rollers: pd.DataFrame, edges: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """Per bin (the last one closed): anomalous count (all rollers), rate among non-straight
    rollers with its 68 % Wilson interval, and the held-out mean predicted probability if
    ``p_anomalous`` is present."""
    labels = rollers["label"].astype(str).to_numpy()
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    nb = len(edges) - 1
    anomalous = np.bincount(idx, weights=labels == POSITIVE, minlength=nb).astype(np.float64)
    binary = np.bincount(idx, weights=labels != STRAIGHT, minlength=nb).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = anomalous / binary
    low, high = fraction_interval(anomalous, binary, 0.68)
    out: dict[str, NDArray[np.float64]] = {
        "count": anomalous,
        "rate": rate,
        "low": low,
        "high": high,
        "n": binary,
        "n_all": np.bincount(idx, minlength=nb).astype(np.float64),
    }
    if "p_anomalous" in rollers:
        keep = labels != STRAIGHT
        psum = np.bincount(idx[keep], weights=rollers["p_anomalous"].to_numpy()[keep], minlength=nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            out["p_mean"] = psum / np.bincount(idx[keep], minlength=nb)
    return out


def _column(rollers: pd.DataFrame, name: str) -> NDArray[np.float64]:
    if name == "m0_norm_pAm2":
        return rollers["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2
    return rollers[name].to_numpy(np.float64)


def _edges(name: str, rollers: pd.DataFrame) -> NDArray[np.float64]:
    x = _column(rollers, name)
    if name == "frequency_hz":
        f = np.unique(x)
        mid = (f[1:] + f[:-1]) / 2
        return (
            np.concatenate(([f[0] - 0.5], mid, [f[-1] + 0.5]))
            if len(f) > 1
            else np.array([f[0] - 0.5, f[0] + 0.5])
        )
    n = {"m0_norm_pAm2": 15, "v0_um_s": 18, "psi_deg": 18}.get(name, 18)
    return np.linspace(x.min(), x.max(), n + 1)


def _rate_axes(
    ax: Any, name: str, rollers: pd.DataFrame, held_out: pd.DataFrame, pd_result: PartialDependence
) -> None:
    """Right-hand axes: simulated rate, partial dependence and held-out predicted rate."""
    edges = _edges(name, rollers)
    centres = (edges[1:] + edges[:-1]) / 2
    if name == "frequency_hz":
        centres = np.unique(_column(rollers, name))
    sim = _binned_rates(_column(rollers, name), rollers, edges)
    held = _binned_rates(_column(held_out, name), held_out, edges)
    # the Wilson interval holds the rate; clipping removes round-off below zero
    yerr = 100 * np.clip([sim["rate"] - sim["low"], sim["high"] - sim["rate"]], 0.0, None)
    ax.errorbar(
        centres,
        100 * sim["rate"],
        yerr=yerr,
        fmt="o",
        ms=3.5,
        color=SIM_COLOUR,
        capsize=2,
        label="simulated rate",
    )
    grid, p = pd_result.one_d[name]
    ax.plot(grid, 100 * p, "-", color=PD_COLOUR, lw=1.8, label="classifier: partial dependence")
    ax.plot(
        centres,
        100 * held["p_mean"],
        "x",
        color=HELD_COLOUR,
        ms=5,
        label="classifier: mean p on held-out",
    )
    ax.set_xlabel(FEATURE_LABELS[name])
    ax.set_ylabel("anomalous among non-straight [%]")
    ax.set_ylim(bottom=0)
    ax.set_title("rate: simulation vs classifier", fontsize=9)


def _count_axes(ax: Any, name: str, rollers: pd.DataFrame) -> None:
    """Left-hand axes: anomalous count per bin over the whole campaign."""
    edges = _edges(name, rollers)
    sim = _binned_rates(_column(rollers, name), rollers, edges)
    if name == "frequency_hz":
        f = np.unique(_column(rollers, name))
        width = 0.6 * np.min(np.diff(f)) if len(f) > 1 else 0.2
        ax.bar(f, sim["count"], width=width, color=SIM_COLOUR, alpha=0.8)
        for fi, c, n_all in zip(f, sim["count"], sim["n_all"], strict=True):
            ax.annotate(
                f"{100 * c / n_all:.2g}%",
                (fi, c),
                ha="center",
                va="bottom",
                fontsize=6,
                rotation=90,
                xytext=(0, 2),
                textcoords="offset points",
            )
        ax.set_ylim(top=1.15 * max(float(sim["count"].max()), 1.0))
    else:
        ax.stairs(sim["count"], edges, fill=True, color=SIM_COLOUR, alpha=0.8)
    ax.set_xlabel(FEATURE_LABELS[name])
    ax.set_ylabel("anomalous rollers [count]")
    title = f"simulation: {int(sim['count'].sum())} anomalous of {len(rollers)}"
    ax.set_title(title + (" (% of all rollers)" if name == "frequency_hz" else ""), fontsize=9)


def _panel_turning(
    axes: tuple[Any, Any],
    rollers: pd.DataFrame,
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    threshold_deg: float,
) -> None:
    """(a): anomalous count against mean turning angle; classifier's p against it."""
    left, right = axes
    theta = rollers["mean_turning_deg"].to_numpy()
    anom = theta[rollers["label"].astype(str).to_numpy() == POSITIVE]
    n_straight = int((rollers["label"].astype(str) == STRAIGHT).sum())
    hi = max(float(anom.max()) if len(anom) else 1.0, 10 * threshold_deg)
    left.hist(anom, bins=np.linspace(threshold_deg, hi, 40), color=SIM_COLOUR, alpha=0.8)
    left.set_xlabel("mean turning angle θ̄ [deg]")
    left.set_ylabel("anomalous rollers [count]")
    left.set_title(
        f"simulation: θ̄ > {threshold_deg:g}° ({n_straight} straight set aside)", fontsize=9
    )
    th = held_out["mean_turning_deg"].to_numpy()
    lo_mag = max(float(-th.min()), 10 * threshold_deg)
    hi_mag = max(float(th.max()), 10 * threshold_deg)
    edges = np.concatenate(
        (
            -np.logspace(np.log10(lo_mag), np.log10(threshold_deg), 10),
            np.logspace(np.log10(threshold_deg), np.log10(hi_mag), 10),
        )
    )
    edges = np.unique(edges)
    idx = np.clip(np.digitize(th, edges) - 1, 0, len(edges) - 2)
    p = held_out["p_anomalous"].to_numpy()
    nb = len(edges) - 1
    n = np.bincount(idx, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        p_mean = np.bincount(idx, weights=p, minlength=nb) / n
    centres = np.where(
        edges[1:] * edges[:-1] > 0,
        np.sign(edges[1:]) * np.sqrt(np.abs(edges[1:] * edges[:-1])),
        0.0,
    )
    right.axvspan(-threshold_deg, threshold_deg, color="0.85", label="straight (set aside)")
    right.plot(
        centres, 100 * p_mean, "x-", color=HELD_COLOUR, ms=5, label="classifier: mean p on held-out"
    )
    if "predicted_anomalous" in held_out:
        flagged = held_out["predicted_anomalous"].to_numpy(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            f_mean = np.bincount(idx, weights=flagged, minlength=nb) / n
        right.plot(
            centres,
            100 * f_mean,
            "s--",
            color=PD_COLOUR,
            ms=3,
            label="classifier: flagged anomalous at threshold",
        )
    right.set_xscale("symlog", linthresh=threshold_deg, linscale=0.5)
    right.set_xlabel("mean turning angle θ̄ [deg] (<0 regular, >0 anomalous)")
    right.set_ylabel("predicted P(anomalous) [%]")
    right.set_ylim(0, 100)
    right.set_title("classifier on held-out rollers", fontsize=9)
    right.legend(fontsize=6, loc="upper left")


def _panel_orientation(
    axes: tuple[Any, ...], rollers: pd.DataFrame, pd_result: PartialDependence, fig: Any
) -> None:
    """(d): maps over azimuth x elevation: anomalous counts in equal-angle cells (the paper's
    map), the simulated rate in equal-area cells, and the partial dependence."""
    counts_ax, rate_ax, pd_ax = axes
    az_e = np.linspace(-180, 180, 13)
    labels = rollers["label"].astype(str).to_numpy()
    az, el = rollers["m0_azimuth_deg"].to_numpy(), rollers["m0_elevation_deg"].to_numpy()
    anom, keep = labels == POSITIVE, labels != STRAIGHT
    angle_e = np.linspace(-90, 90, 10)
    k_angle, _, _ = np.histogram2d(az[anom], el[anom], bins=(az_e, angle_e))
    area_e = np.degrees(np.arcsin(np.linspace(-1, 1, 10)))  # equal-area cells
    n, _, _ = np.histogram2d(az[keep], el[keep], bins=(az_e, area_e))
    k, _, _ = np.histogram2d(az[anom], el[anom], bins=(az_e, area_e))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = 100 * k / n
    g_az, g_el, p = pd_result.two_d
    vmax = float(np.nanmax([np.nanmax(rate), 100 * np.max(p)]))
    m0 = counts_ax.pcolormesh(az_e, angle_e, k_angle.T, vmin=0, cmap="magma")
    m1 = rate_ax.pcolormesh(az_e, area_e, rate.T, vmin=0, vmax=vmax, cmap="magma")
    m2 = pd_ax.pcolormesh(
        g_az, g_el, 100 * np.asarray(p).T, vmin=0, vmax=vmax, cmap="magma", shading="nearest"
    )
    for ax, title in (
        (counts_ax, "simulation: anomalous count (30° × 20° cells)"),
        (rate_ax, "simulated rate (equal-area cells)"),
        (pd_ax, "classifier: partial dependence"),
    ):
        ax.set_xlabel(FEATURE_LABELS["m0_azimuth_deg"])
        ax.set_ylabel(FEATURE_LABELS["m0_elevation_deg"])
        ax.set_xticks([-180, -90, 0, 90, 180])
        ax.set_yticks([-90, -45, 0, 45, 90])
        ax.set_xlim(-180, 180)
        ax.set_ylim(-90, 90)
        ax.set_title(title, fontsize=9)
    fig.colorbar(m0, ax=counts_ax, label="anomalous rollers [count]")
    fig.colorbar(m1, ax=rate_ax, label="anomalous [%]")
    fig.colorbar(m2, ax=pd_ax, label="P(anomalous) [%]")


_PANEL_FEATURE = {"b": "frequency_hz", "c": "m0_norm_pAm2", "e": "v0_um_s", "f": "psi_deg"}
_PANEL_TITLE = {
    "a": "(a) mean turning angle",
    "b": "(b) field frequency",
    "c": "(c) moment magnitude",
    "d": "(d) moment orientation",
    "e": "(e) initial speed",
    "f": "(f) initial velocity direction",
}


def _draw(
    key: str,
    axes: tuple[Any, ...],
    fig: Any,
    rollers: pd.DataFrame,
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    threshold_deg: float,
) -> None:
    if key == "a":
        _panel_turning((axes[0], axes[1]), rollers, held_out, pd_result, threshold_deg)
    elif key == "d":
        _panel_orientation(axes, rollers, pd_result, fig)
    else:
        name = _PANEL_FEATURE[key]
        _count_axes(axes[0], name, rollers)
        _rate_axes(axes[1], name, rollers, held_out, pd_result)
        if key == "b":
            axes[1].legend(fontsize=6, loc="upper left")


def plot_fig4(
    rollers: pd.DataFrame,
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    path: str | os.PathLike[str],
    *,
    threshold_deg: float = 0.01,
) -> list[Path]:
    """Write ``fig4.png`` (all six panels) and ``fig4a.png`` … ``fig4f.png`` beside it.

    Parameters
    ----------
    rollers : DataFrame
        The whole campaign (``rollers.parquet``).
    held_out : DataFrame
        Held-out rollers (all labels) with a ``p_anomalous`` column from the classifier.
    pd_result : PartialDependence
        The classifier's partial dependence.
    path : path
        The combined figure.
    threshold_deg : float
        The label threshold on the mean turning angle [deg].

    Returns
    -------
    list of Path
        The per-panel PNGs.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    draw: Callable[[str, tuple[Any, ...], Any], None] = lambda key, axes, fig: _draw(  # noqa: E731
        key, axes, fig, rollers, held_out, pd_result, threshold_deg
    )
    fig = plt.figure(figsize=(17, 12), layout="constrained")
    sub = fig.subfigures(3, 2, wspace=0.03, hspace=0.04)
    for key, sf in zip(PANELS, np.asarray(sub, dtype=object).ravel(), strict=True):
        axes = sf.subplots(1, 3 if key == "d" else 2)
        sf.suptitle(_PANEL_TITLE[key], fontsize=11, fontweight="bold")
        draw(key, tuple(axes), sf)
    fig.suptitle(
        f"Fig. 4 reproduced: simulation ({len(rollers)} rollers) beside the random-forest "
        f"classifier ({len(held_out)} held-out rollers)",
        fontsize=13,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
    panels = []
    for key in PANELS:
        wide = key == "d"
        fig, axes = plt.subplots(
            1, 3 if wide else 2, figsize=(13 if wide else 9, 3.8), layout="constrained"
        )
        fig.suptitle(_PANEL_TITLE[key], fontsize=11, fontweight="bold")
        draw(key, tuple(axes), fig)
        p = path.with_name(f"{path.stem}{key}{path.suffix}")
        fig.savefig(p, dpi=110)
        plt.close(fig)
        panels.append(p)
    return panels
