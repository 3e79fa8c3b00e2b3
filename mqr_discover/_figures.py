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
        ``trajectories.parquet`` (long format, DESIGN §4).
    rollers : DataFrame
        ``rollers.parquet``, for each kept roller's frequency, field and label.
    path : path
        PNG to write.
    max_per_label : int
        Examples per (frequency, label) cell.
    """
    import matplotlib

    matplotlib.use("Agg")  # files only, whatever the user's default backend
    import matplotlib.pyplot as plt
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    info = rollers.set_index("roller_id").loc[trajectories["roller_id"].unique()]
    pairs = zip(info["field_mT"], info["frequency_hz"], strict=True)
    blocks = sorted({(float(b), float(f)) for b, f in pairs})
    labels = ("regular", "anomalous")
    n_rows, n_cols = len(blocks), len(labels) * max_per_label
    fig, axes = plt.subplots(
        n_rows, n_cols, figsize=(1.9 * n_cols, 1.9 * n_rows + 0.6), squeeze=False
    )
    groups = trajectories.groupby("roller_id")
    for r, (field, freq) in enumerate(blocks):
        here = info[(info["field_mT"] == field) & (info["frequency_hz"] == freq)]
        for li, label in enumerate(labels):
            ids = here.index[here["label"].astype(str) == label][:max_per_label]
            for j in range(max_per_label):
                ax = axes[r, li * max_per_label + j]
                ax.set_xticks([])
                ax.set_yticks([])
                for side in ax.spines.values():
                    side.set_visible(False)
                if j >= len(ids):
                    continue
                g = groups.get_group(ids[j])
                x, y = g["x_um"].to_numpy(), g["y_um"].to_numpy()
                colour = "tab:blue" if label == "regular" else "tab:red"
                ax.plot(x, y, color=colour, lw=0.8)
                ax.plot(x[0], y[0], "o", color="k", ms=2.5)
                ax.set_aspect("equal", adjustable="datalim")
                extent = max(np.ptp(x), np.ptp(y), 1e-6)
                bar = _scale_bar_length(extent)
                ax.add_artist(
                    AnchoredSizeBar(
                        ax.transData, bar, f"{bar:g} µm", "lower right", frameon=False,
                        size_vertical=0, fontproperties={"size": 6},
                    )
                )  # fmt: skip
                v0 = info.loc[ids[j], "v0_um_s"]
                ax.set_title(f"#{ids[j]}  v0={v0:.0f} µm/s", fontsize=6)
        multi_field = len({b for b, _ in blocks}) > 1
        name = f"{freq:g} Hz" + (f"\n{field:g} mT" if multi_field else "")
        axes[r, 0].set_ylabel(name, fontsize=8)
    for li, label in enumerate(labels):
        axes[0, li * max_per_label].annotate(
            f"{label} ({'CW' if label == 'regular' else 'CCW'})",
            xy=(0, 1.25), xycoords="axes fraction", fontsize=9, weight="bold",
        )  # fmt: skip
    fig.suptitle("Simulated MQR trajectories in a CW rotating field (dot: start)", fontsize=10)
    # A fixed layout: tight_layout would draw the 40-odd panels once more just to measure them.
    top = 1.0 - 0.75 / fig.get_figheight()
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.01, top=top, wspace=0.08, hspace=0.3)
    fig.savefig(path, dpi=130)
    plt.close(fig)
