"""``phase_diagram.png``: the anomalous fraction over one or two axes of the sweep."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from .._stats import fraction_interval
from ..campaign import PRESETS
from ._grid import AXES, RANGE_AXES, SweepGrid

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_PAPER = PRESETS["paper"].design
#: The paper's campaign, from the ``paper`` preset: field magnitude [mT] and frequency range [Hz].
PAPER_FIELD_MT = _PAPER.fields_mT[0]
PAPER_FREQUENCIES_HZ = (min(_PAPER.frequencies_hz), max(_PAPER.frequencies_hz))

_LABELS = {
    "frequency_hz": "frequency f [Hz]",
    "field_mT": "field B0 [mT]",
    "mobility": "mobility mu [1/(N m s)]",
    "mu_r": "rolling mobility mu_r [1/(N m s)]",
    "mu_perp": "sliding mobility mu_perp [1/(N m s)]",
    "mu_t": "tangential mobility mu_t [1/(N m s)]",
    "dt_s": "time step dt [s]",
    "prealign_s": "pre-alignment T_pre [s]",
}


def figure_axes(grid: SweepGrid) -> tuple[str, ...]:
    """The axes drawn: the grid's ``[figure]`` choice, else frequency and field if both are
    swept, else the first two axes with more than one value (x first)."""
    if grid.figure_axes:
        return grid.figure_axes
    varying = [a.name for a in grid.axes if len(a.values) > 1] or [grid.axes[0].name]
    if {"frequency_hz", "field_mT"} <= set(varying):
        return ("frequency_hz", "field_mT")
    return tuple(varying[:2])


def _axis_codes(grid: SweepGrid, name: str, summary: pd.DataFrame) -> tuple[np.ndarray, list[str]]:
    """Per summary row the index of its value on axis ``name``, and the tick labels."""
    values = grid.values_of(name)
    index = {value: i for i, value in enumerate(values)}
    codes = np.array([index[p.get(name)] for p in grid.points()], dtype=np.int64)  # type: ignore[index]
    order = summary["point_id"].to_numpy()
    ticks = [f"{v[0]:.3g}-{v[1]:.3g}" if isinstance(v, tuple) else f"{v:.4g}" for v in values]
    return codes[order], ticks


def pooled_fraction(
    grid: SweepGrid, summary: pd.DataFrame, axes: tuple[str, ...]
) -> tuple[np.ndarray, list[list[str]]]:
    """Anomalous fraction per cell of ``axes``, pooling the rollers of every other axis.

    Returns
    -------
    fraction : ndarray, shape (len(x values),) or (len(y values), len(x values))
        Anomalous rollers / rollers in the cell.
    ticks : list of list of str
        Tick labels of each drawn axis.
    """
    shape: list[int] = []
    codes: list[np.ndarray] = []
    ticks: list[list[str]] = []
    for name in reversed(axes):  # rows are y, columns x
        c, t = _axis_codes(grid, name, summary)
        codes.append(c)
        ticks.insert(0, t)
        shape.append(len(t))
    index = np.ravel_multi_index(tuple(codes), tuple(shape))
    size = int(np.prod(shape))
    k = np.bincount(index, summary["n_anomalous"].to_numpy(), minlength=size)
    n = np.bincount(index, summary["n_rollers"].to_numpy(), minlength=size)
    return (k / n).reshape(shape), ticks


def phase_diagram(summary: pd.DataFrame, grid: SweepGrid) -> Figure:
    """The anomalous fraction [%] over the figure axes.

    With two axes: a colour map with contour lines, cells at the grid values (numeric axes
    on their own scale, ranges as categories); with one axis: the fraction with its Wilson
    interval. Axes not drawn are pooled (rollers summed over their values). The paper's
    operating line (its field and frequency range, from the ``paper`` preset) is drawn wherever
    the drawn axes show it.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; ``fig.savefig(path)`` writes it.
    """
    from matplotlib.figure import Figure

    axes = figure_axes(grid)
    fraction, ticks = pooled_fraction(grid, summary, axes)
    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.subplots()
    if len(axes) == 1:
        _one_axis(ax, grid, summary, axes[0], 100 * fraction, ticks[0])
    else:
        _two_axes(fig, ax, grid, axes, 100 * fraction, ticks)
    pooled = [a.name for a in grid.axes if a.name not in axes and len(a.values) > 1]
    title = f"Anomalous rollers, {grid.rollers_per_point:,} per point"
    if pooled:
        title += f"\n(pooled over {', '.join(pooled)})"
    ax.set_title(title, fontsize=10)
    return fig


def png_bytes(fig: Figure, *, dpi: int = 120) -> bytes:
    """The PNG file of ``fig``."""
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _numeric(grid: SweepGrid, name: str) -> np.ndarray | None:
    """The axis values as numbers, or ``None`` for a range axis."""
    return None if name in RANGE_AXES else np.asarray(grid.values_of(name), dtype=float)


def _two_axes(fig, ax, grid, axes, percent, ticks) -> None:
    coords = []
    for name, labels in zip(axes, ticks, strict=True):
        values = _numeric(grid, name)
        coords.append(np.arange(len(labels), dtype=float) if values is None else values)
    x, y = coords
    mesh = ax.pcolormesh(x, y, percent, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="anomalous [%]")
    levels = _contour_levels(percent)
    if percent.shape[0] > 1 and percent.shape[1] > 1 and len(levels):
        lines = ax.contour(x, y, percent, levels=levels, colors="white", linewidths=0.8)
        ax.clabel(lines, fmt="%.2g", fontsize=7)
    for name, setter, labels in (
        (axes[0], ax.set_xticks, ticks[0]),
        (axes[1], ax.set_yticks, ticks[1]),
    ):
        if _numeric(grid, name) is None:
            setter(np.arange(len(labels)), labels)
    ax.set_xlabel(_label(axes[0]))
    ax.set_ylabel(_label(axes[1]))
    _operating_line(ax, grid, axes)


def _contour_levels(percent: np.ndarray) -> np.ndarray:
    """Round contour levels strictly inside the data's range (none for constant data)."""
    from matplotlib.ticker import MaxNLocator

    low, high = float(np.nanmin(percent)), float(np.nanmax(percent))
    if not high > low:
        return np.zeros(0)
    ticks = np.asarray(MaxNLocator(nbins=6).tick_values(low, high), dtype=float)
    return ticks[(ticks > low) & (ticks < high)]


def _one_axis(ax, grid, summary, name, percent, labels) -> None:
    values = _numeric(grid, name)
    x = np.arange(len(labels), dtype=float) if values is None else values
    codes, _ = _axis_codes(grid, name, summary)
    k = np.bincount(codes, summary["n_anomalous"].to_numpy(), minlength=len(x))
    n = np.bincount(codes, summary["n_rollers"].to_numpy(), minlength=len(x))
    low, high = fraction_interval(k, n)
    ax.fill_between(x, 100 * low, 100 * high, alpha=0.3, label="95 % Wilson interval")
    ax.plot(x, percent, "o-", label="anomalous fraction")
    if values is None:
        ax.set_xticks(x, labels)
    ax.set_xlabel(_label(name))
    ax.set_ylabel("anomalous [%]")
    _operating_line(ax, grid, (name,))
    ax.legend(fontsize=8)


def _operating_line(ax, grid: SweepGrid, axes: tuple[str, ...]) -> None:
    """Mark the paper's campaign (its field and frequency range) where the drawn axes show it."""
    f0, f1 = PAPER_FREQUENCIES_HZ
    label = f"paper: {PAPER_FIELD_MT:g} mT, {f0:g}-{f1:g} Hz"
    style = {"color": "red", "linewidth": 2.0, "label": label}
    if axes == ("frequency_hz", "field_mT"):
        ax.plot([f0, f1], [PAPER_FIELD_MT, PAPER_FIELD_MT], **style)
    elif axes == ("field_mT", "frequency_hz"):
        ax.plot([PAPER_FIELD_MT, PAPER_FIELD_MT], [f0, f1], **style)
    elif axes[0] == "frequency_hz":
        ax.axvspan(f0, f1, color="red", alpha=0.08, label=style["label"])
    elif axes[0] == "field_mT":
        ax.axvline(PAPER_FIELD_MT, color="red", linestyle="--", label=style["label"])
    elif len(axes) > 1 and axes[1] == "frequency_hz":
        ax.axhspan(f0, f1, color="red", alpha=0.08, label=style["label"])
    elif len(axes) > 1 and axes[1] == "field_mT":
        ax.axhline(PAPER_FIELD_MT, color="red", linestyle="--", label=style["label"])
    else:
        return
    ax.legend(fontsize=8, loc="upper right")


def _label(name: str) -> str:
    return _LABELS.get(name, AXES.get(name, name))
