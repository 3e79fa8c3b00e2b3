"""The figures of ``fit-sindy``: a rollout beside its reference, and the noise sweep. Pure
functions of data; matplotlib is imported inside them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def plot_rollout(
    path: Path,
    t_s: FloatArray,
    reference: FloatArray,
    predicted: FloatArray,
    *,
    title: str,
    reference_label: str = "reference simulator",
) -> None:
    """A reference trajectory against the recovered model for one roller.

    Parameters
    ----------
    t_s : ndarray, shape (S,)
    reference, predicted : ndarray, shape (S, 5)
        ``vx vy mx my mz`` [µm/s, pAm2].
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.integrate import cumulative_trapezoid

    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), constrained_layout=True)
    labels = ["vx [µm/s]", "vy [µm/s]", "mx [pAm2]", "my [pAm2]", "mz [pAm2]"]
    for k, ax in enumerate(axes.flat[:5]):
        ax.plot(t_s, reference[:, k], color="k", lw=1.8, label=reference_label)
        ax.plot(t_s, predicted[:, k], color="tab:orange", lw=1.2, ls="--", label="recovered model")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(labels[k])
    axes.flat[0].legend(fontsize=8)
    ax = axes.flat[5]
    for data, style in (
        (reference, dict(color="k", lw=1.8)),
        (predicted, dict(color="tab:orange", lw=1.2, ls="--")),
    ):
        ok = np.all(np.isfinite(data), axis=1)
        x = cumulative_trapezoid(data[ok, 0], t_s[ok], initial=0.0)
        y = cumulative_trapezoid(data[ok, 1], t_s[ok], initial=0.0)
        ax.plot(x, y, **style)
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    ax.set_aspect("equal", adjustable="datalim")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_noise_sweep(path: Path, table: pd.DataFrame) -> None:
    """Support F1 and coefficient error against the noise level (or, without a truth, the
    number of terms and the rollout error against the data)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax1 = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    pct = 100 * table["noise"].to_numpy(dtype=float)
    scored = table["support_f1"].notna().all()
    ax1.set_xlabel("noise [% of each state variable's std]")
    ax2 = ax1.twinx()
    if scored:
        ax1.plot(pct, table["support_f1"].astype(float), "o-", color="tab:blue")
        ax1.set_ylim(0, 1.05)
        ax1.set_ylabel("support F1", color="tab:blue")
        ax2.semilogy(pct, table["coef_rel_error"].astype(float), "s--", color="tab:red")
        ax2.set_ylabel("relative coefficient error", color="tab:red")
    else:
        ax1.plot(pct, table["n_terms"].astype(float), "o-", color="tab:blue")
        ax1.set_ylabel("terms recovered", color="tab:blue")
        ax2.semilogy(pct, table["rollout_rel_error_data"].astype(float), "s--", color="tab:red")
        ax2.set_ylabel("rollout error against the data", color="tab:red")
    ax1.set_title("SINDy recovery against measurement noise")
    fig.savefig(path, dpi=110)
    plt.close(fig)
