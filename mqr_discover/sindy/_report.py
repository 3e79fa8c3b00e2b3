"""The files of ``fit-sindy`` (docs/file-format.md): ``sindy.json``, ``equations.txt`` and figures."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ._library import STATE

FloatArray = NDArray[np.float64]


def _clean(value: Any) -> Any:
    """JSON-ready: numpy scalars and arrays to Python, non-finite floats to ``None``."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Write strict JSON (``inf``/``nan`` become ``null``)."""
    path.write_text(json.dumps(_clean(payload), indent=1, allow_nan=False) + "\n")


def format_equations(
    feature_names: Sequence[str],
    coef: FloatArray,
    truth: FloatArray,
    *,
    thresholds: Sequence[float] | None = None,
) -> str:
    """Recovered beside true, term by term, for every equation.

    Terms that are non-zero in either matrix are listed, true terms first; the last column flags
    ``missed`` (true, not recovered) and ``spurious`` (recovered, not true).
    """
    lines = [
        "Recovered equations beside the truth (scaled units: um, s, pAm2 = 1e-12 A m^2, mT).",
        "",
    ]
    for i, eq in enumerate(STATE):
        rows = [j for j in range(len(feature_names)) if truth[i, j] != 0]
        rows += [j for j in range(len(feature_names)) if coef[i, j] != 0 and truth[i, j] == 0]
        head = f"d{eq}/dt"
        if thresholds is not None:
            head += f"   (threshold {thresholds[i]:g})"
        lines.append(head)
        lines.append(f"  {'term':<16} {'recovered':>14} {'true':>14}  {'rel. error':>10}")
        for j in rows:
            rec, tru = coef[i, j], truth[i, j]
            if tru == 0:
                note, err = "spurious", ""
            elif rec == 0:
                note, err = "missed", ""
            else:
                note, err = "", f"{abs(rec - tru) / abs(tru):.2e}"
            lines.append(
                f"  {feature_names[j]:<16} {rec:>+14.7g} {tru:>+14.7g}  {err:>10}  {note}".rstrip()
            )
        lines.append("")
    return "\n".join(lines)


def plot_rollout(
    path: Path,
    t_s: FloatArray,
    reference: FloatArray,
    predicted: FloatArray,
    *,
    title: str,
) -> None:
    """Reference simulator against the recovered model for one roller.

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
        ax.plot(t_s, reference[:, k], color="k", lw=1.8, label="reference simulator")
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
        ax.plot(x, y, **style)  # type: ignore[arg-type]
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    ax.set_aspect("equal", adjustable="datalim")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_noise_sweep(path: Path, table: pd.DataFrame) -> None:
    """Support F1 and coefficient error against the noise level."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax1 = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    pct = 100 * table["noise"].to_numpy()
    ax1.plot(pct, table["support_f1"], "o-", color="tab:blue", label="support F1")
    ax1.set_ylim(0, 1.05)
    ax1.set_xlabel("noise [% of each state variable's std]")
    ax1.set_ylabel("support F1", color="tab:blue")
    ax2 = ax1.twinx()
    ax2.semilogy(pct, table["coef_rel_error"], "s--", color="tab:red", label="coefficient error")
    ax2.set_ylabel("relative coefficient error", color="tab:red")
    ax1.set_title("SINDy recovery against measurement noise")
    fig.savefig(path, dpi=110)
    plt.close(fig)
