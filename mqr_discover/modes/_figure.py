"""The modes figure (the paper's Fig. 3 and S1–S4): the mode distribution per frequency as
stacked bars, and an example trajectory per (mode, frequency)."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd

from reference_model import MODE_NAMES, Trajectories

from ..campaign._figure import _scale_bar_length

#: Colour of each mode (regular blues, anomalous reds, straight grey).
MODE_COLOURS = {
    "circular": "#08519c",
    "helical": "#3182bd",
    "helical-wavy": "#9ecae1",
    "loop": "#a50f15",
    "open-loop": "#de2d26",
    "wavy": "#fc9272",
    "straight": "#969696",
}


def plot_modes(
    table: pd.DataFrame,
    examples: pd.DataFrame,
    trajectories: Trajectories | None,
    path: str | os.PathLike[str],
) -> None:
    """Stacked bars of the modes per frequency over an example per (mode, frequency).

    Parameters
    ----------
    table : DataFrame
        :func:`~mqr_discover.modes.mode_table` of the campaign (one field).
    examples : DataFrame
        ``roller_id, frequency_hz, mode`` of the examples, in the order of ``trajectories``.
    trajectories : Trajectories or None
        Their simulated trajectories.
    path : path
        PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    freqs = sorted(table["frequency_hz"].unique())
    n_cols = len(freqs)
    cell = 1.15
    fig = Figure(figsize=(1.4 + cell * n_cols, 3.2 + cell * len(MODE_NAMES)))
    height = fig.get_size_inches()[1]
    bars = fig.add_axes((0.12, 1 - 2.2 / height, 0.85, 1.8 / height))
    grouped = table.groupby("frequency_hz")[[f"{m}_pct" for m in MODE_NAMES]].mean()
    bottom = np.zeros(len(freqs))
    x = np.arange(len(freqs))
    for mode in MODE_NAMES:
        share = grouped.loc[freqs, f"{mode}_pct"].to_numpy()
        bars.bar(x, share, bottom=bottom, color=MODE_COLOURS[mode], label=mode, width=0.8)
        bottom += share
    bars.set_xticks(x, [f"{f:g}" for f in freqs])
    bars.set_ylabel("rollers [%]")
    bars.set_xlabel("frequency [Hz]")
    bars.set_ylim(0, 100)
    bars.legend(ncols=4, fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    grid = fig.add_axes((0.12, 0.01, 0.85, (cell * len(MODE_NAMES)) / height))
    grid.set_xlim(0, n_cols)
    grid.set_ylim(-len(MODE_NAMES), 0)
    grid.set_aspect("equal")
    grid.axis("off")
    for r, mode in enumerate(MODE_NAMES):
        grid.text(
            -0.05, -r - 0.5, mode, ha="right", va="center", fontsize=8, color=MODE_COLOURS[mode]
        )
    if trajectories is not None:
        for k, (_, row) in enumerate(examples.iterrows()):
            c, r = freqs.index(row["frequency_hz"]), MODE_NAMES.index(str(row["mode"]))
            xy = trajectories.position_m[k] * 1e6
            xy = xy - (xy.max(axis=0) + xy.min(axis=0)) / 2
            extent = float(np.max(np.ptp(xy, axis=0))) or 1.0
            scale = 0.8 / extent
            grid.plot(
                c + 0.5 + xy[:, 0] * scale,
                -r - 0.5 + xy[:, 1] * scale,
                lw=0.6,
                color=MODE_COLOURS[str(row["mode"])],
            )
            bar = _scale_bar_length(extent)
            grid.plot([c + 0.08, c + 0.08 + bar * scale], [-r - 0.93] * 2, color="k", lw=1)
            grid.text(c + 0.08, -r - 0.9, f"{bar:g} µm", fontsize=5, va="bottom")
    for c, f in enumerate(freqs):
        grid.text(c + 0.5, 0.02, f"{f:g} Hz", ha="center", va="bottom", fontsize=7)
    fig.savefig(path, dpi=110)
