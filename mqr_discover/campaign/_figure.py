"""Figures of the simulated trajectories (the paper's Fig. 3 style)."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd


def _scale_bar_length(extent_um: float) -> float:
    """A round scale-bar length of about a quarter of the panel [µm]."""
    target = max(extent_um / 4.0, 1e-3)
    power = 10 ** np.floor(np.log10(target))
    for step in (5, 2, 1):
        if step * power <= target:
            return float(step * power)
    return float(power)


def plot_example_trajectories(
    trajectories: pd.DataFrame,
    rollers: pd.DataFrame,
    path: str | os.PathLike[str],
    *,
    max_per_label: int = 2,
) -> None:
    """Regular and anomalous example trajectories per frequency, with scale bars in µm.

    Parameters
    ----------
    trajectories : DataFrame
        ``trajectories.parquet`` (long format, docs/file-format.md).
    rollers : DataFrame
        ``rollers.parquet``, for each kept roller's frequency, field and label.
    path : path
        PNG to write.
    max_per_label : int
        Examples per (frequency, label) cell.
    """
    import matplotlib

    matplotlib.use("Agg")  # files only, whatever the user's default backend
    from matplotlib.figure import Figure

    info = rollers.set_index("roller_id").loc[trajectories["roller_id"].unique()]
    pairs = zip(info["field_mT"], info["frequency_hz"], strict=True)
    blocks = sorted({(float(b), float(f)) for b, f in pairs})
    multi_field = len({b for b, _ in blocks}) > 1
    labels = ("regular", "anomalous")
    n_rows, n_cols = len(blocks), len(labels) * max_per_label
    # One invisible Axes in "cell" units (cell (r, c) spans x in [c, c+1], y in [-r-1, -r]),
    # each trajectory scaled into its cell: ~40 separate Axes cost a second to build and draw.
    cell_in, left_in, top_in = 1.9, 0.5, 0.5  # cell size and margins [inch]
    fig = Figure(figsize=(left_in + cell_in * n_cols, top_in + cell_in * (n_rows + 0.25)))
    width, height = fig.get_size_inches()
    ax = fig.add_axes((left_in / width, 0.0, 1.0 - left_in / width, 1.0 - top_in / height))
    ax.set_xlim(0, n_cols)
    ax.set_ylim(-n_rows, 0.25)
    ax.set_aspect("equal")
    ax.set_axis_off()
    groups = trajectories.groupby("roller_id")
    for r, (field, freq) in enumerate(blocks):
        here = info[(info["field_mT"] == field) & (info["frequency_hz"] == freq)]
        name = f"{freq:g} Hz" + (f"\n{field:g} mT" if multi_field else "")
        ax.text(-0.05, -r - 0.5, name, ha="right", va="center", rotation=90, fontsize=8)
        for li, label in enumerate(labels):
            ids = here.index[here["label"].astype(str) == label][:max_per_label]
            for j, rid in enumerate(ids):
                g = groups.get_group(rid)
                x, y = g["x_um"].to_numpy(), g["y_um"].to_numpy()
                extent = max(np.ptp(x), np.ptp(y), 1e-6)
                scale = 0.72 / extent  # cell units per µm
                col = li * max_per_label + j
                cx, cy = col + 0.5, -r - 0.47
                px = cx + (x - 0.5 * (x.max() + x.min())) * scale
                py = cy + (y - 0.5 * (y.max() + y.min())) * scale
                colour = "tab:blue" if label == "regular" else "tab:red"
                ax.plot(px, py, color=colour, lw=0.8)
                ax.plot(px[0], py[0], "o", color="k", ms=2.5)
                bar = _scale_bar_length(extent)
                x1 = col + 0.95
                ax.plot([x1 - bar * scale, x1], [-r - 0.93] * 2, color="k", lw=1.2)
                ax.text(
                    x1 - 0.5 * bar * scale,
                    -r - 0.92,
                    f"{bar:g} µm",
                    ha="center",
                    va="bottom",
                    fontsize=6,
                )
                v0 = info.loc[rid, "v0_um_s"]
                ax.text(
                    col + 0.5,
                    -r - 0.02,
                    f"#{rid}  v0={v0:.0f} µm/s",
                    ha="center",
                    va="top",
                    fontsize=6,
                )
    for li, label in enumerate(labels):
        ax.text(
            li * max_per_label + 0.02,
            0.05,
            f"{label} ({'CW' if label == 'regular' else 'CCW'})",
            fontsize=9,
            weight="bold",
            va="bottom",
        )
    fig.suptitle("Simulated MQR trajectories in a CW rotating field (dot: start)", fontsize=10)
    fig.savefig(path, dpi=130, pil_kwargs={"compress_level": 1})  # fast: the PNG is a preview
