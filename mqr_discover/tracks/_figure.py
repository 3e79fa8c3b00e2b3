"""The figure of ``mqr-discover tracks``: position and speed over time of a few particles, as in
the paper's Fig. 2, with the fitted model drawn over the measurement."""

from __future__ import annotations

import os

import pandas as pd

from ._example import Example


def plot_examples(
    examples: list[Example], table: pd.DataFrame, path: str | os.PathLike[str]
) -> None:
    """Draw ``examples`` (one column each: x and y over time, then speed) to ``path`` (PNG).

    Measurements are dots, the fitted model (when there is one) a line; the shaded band is the
    fitting window, beyond which the model is a prediction.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(examples), 1)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 5.6), squeeze=False, sharex="col")
    rows = table.set_index("particle")
    for col, ex in enumerate(examples):
        top, bottom = axes[0, col], axes[1, col]
        info = rows.loc[ex.particle]
        title = f"particle {ex.particle}: {info['label']} (θ̄ = {info['mean_turning_deg']:.3g}°)"
        for k, (name, colour) in enumerate((("x", "tab:blue"), ("y", "tab:orange"))):
            top.plot(ex.t_s, ex.xy_um[:, k], ".", ms=2, color=colour, label=f"{name} measured")
            if ex.model_xy_um is not None and ex.model_t_s is not None:
                top.plot(
                    ex.model_t_s,
                    ex.model_xy_um[:, k],
                    "-",
                    lw=1,
                    color="k",
                    label="model" if k else None,
                )
        bottom.plot(
            ex.speed_t_s, ex.speed_um_s, ".", ms=2, color="tab:green", label="measured (smoothed)"
        )
        if ex.model_speed_um_s is not None and ex.model_t_s is not None:
            bottom.plot(ex.model_t_s, ex.model_speed_um_s, "-", lw=1, color="k", label="model")
            title += f"\npredicted {info['predicted_label']}, rms {info['rms_um']:.2g} µm"
        if ex.fit_window_s is not None:
            for ax in (top, bottom):
                ax.axvspan(0.0, ex.fit_window_s, color="0.9", zorder=0)
        top.set_title(title, fontsize=9)
        top.set_ylabel("position from start [µm]")
        bottom.set_ylabel("speed [µm/s]")
        bottom.set_xlabel("time [s]")
        top.legend(fontsize=7, loc="best")
        bottom.legend(fontsize=7, loc="best")
    if not examples:
        axes[0, 0].text(0.5, 0.5, "no particle to draw", ha="center", va="center")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
