"""Text and JSON of a tracks result: pure functions of the result's data."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from reference_model import LABEL_NAMES

from .._io import environment, package_version, utc_now
from ._label import LABEL_INTERVAL_S
from ._orient import AMBIGUITY

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from ._result import TracksResult

SKIPPED_SHOWN = 10


def orientation_line(result: TracksResult) -> str:
    """How the y axis and the field phase were chosen."""
    o = result.orientation
    line = f"y axis {o.y_axis} ({o.y_axis_source}"
    if o.y_axis_source == "fitted":
        line += ": probes converged " + ", ".join(f"{k} {v}" for k, v in o.converged.items())
    line += f"); field phase at frame 0 {o.field_phase_deg:.4g} deg ({o.phase_source}"
    if o.phase_source == "fitted":
        line += f", +/- {o.phase_err_deg:.2g} deg; {AMBIGUITY}"
    return line + ")"


def summary_lines(result: TracksResult) -> list[str]:
    """The lines ``mqr-discover tracks`` prints."""
    t = result.table
    counts = t["label"].value_counts()
    lines = [
        f"{len(t)} particle(s) analysed, {len(result.skipped)} skipped; labels: "
        + ", ".join(f"{name} {int(counts.get(name, 0))}" for name in LABEL_NAMES)
        + f" ({int(t['label_uncertain'].sum())} uncertain at this noise)"
    ]
    for s in result.skipped[:SKIPPED_SHOWN]:
        lines.append(f"  skipped particle {s.particle} ({s.n_frames} frames): {s.reason}")
    if len(result.skipped) > SKIPPED_SHOWN:
        lines.append(f"  ... and {len(result.skipped) - SKIPPED_SHOWN} more (see skipped.csv)")
    gaps = int((t["n_missing_frames"] > 0).sum())
    if gaps:
        lines.append(
            f"{gaps} particle(s) have bridged gaps ({int(t['n_missing_frames'].sum())} missing "
            "frames in all): labelled across them, fitted on the frames that exist"
        )
    sources = t["noise_source"].value_counts()
    lines.append(
        "noise: "
        + ", ".join(f"{k} for {int(v)}" for k, v in sources.items())
        + f" (median {float(np.median(t['noise_um'])):.3g} um)"
    )
    lines.append(orientation_line(result))
    if "converged" in t:
        ok = t["converged"].to_numpy(bool)
        agree = (t["predicted_label"] == t["label"]).to_numpy(bool)
        budget = int((t["fit_status"] != "ok").sum())
        lines.append(
            f"inference: {int(ok.sum())}/{len(t)} converged (rms <= "
            f"{result.settings.fit.converged_factor:g} x noise), median rms "
            f"{float(np.median(t['rms_um'])):.3g} um; predicted label = measured label for "
            f"{int(agree[ok].sum())}/{int(ok.sum())} converged"
            + (f"; {budget} stopped at the time budget" if budget else "")
        )
    lines.extend(f"warning: {w}" for w in result.warnings)
    lines.append(f"wall time {result.wall_time_s:.1f} s")
    return lines


def manifest(result: TracksResult) -> dict[str, Any]:
    """The content of ``manifest.json`` (JSON types, non-finite numbers as null)."""
    t = result.table
    out: dict[str, Any] = {
        "kind": "mqr-discover tracks",
        "version": package_version(),
        "created_utc": utc_now(),
        "source": result.source,
        "parameters": dataclasses.asdict(result.params),
        "environment": environment(),
        "settings": dataclasses.asdict(result.settings),
        "orientation": result.orientation.to_dict(),
        "label_interval_s": LABEL_INTERVAL_S,
        "n_analysed": len(t),
        "n_skipped": len(result.skipped),
        "skipped": [dataclasses.asdict(s) for s in result.skipped],
        "label_counts": {n: int((t["label"] == n).sum()) for n in LABEL_NAMES},
        "n_uncertain": int(t["label_uncertain"].sum()),
        "noise_sources": {str(k): int(v) for k, v in t["noise_source"].value_counts().items()},
        "warnings": list(result.warnings),
        "wall_time_s": result.wall_time_s,
    }
    if "converged" in t:
        out["n_converged"] = int(t["converged"].sum())
        out["median_rms_um"] = float(np.median(t["rms_um"]))
        out["n_time_budget"] = int((t["fit_status"] != "ok").sum())
    return out
