"""Text and JSON of a tracks result: pure functions of the result's data."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pandas as pd

from reference_model import LABEL_NAMES, RollerParameters

from ._label import LABEL_INTERVAL_S
from ._orient import AMBIGUITY, Orientation
from ._read import Skipped
from ._settings import TracksSettings

SKIPPED_SHOWN = 10


def orientation_line(o: Orientation) -> str:
    """How the y axis and the field phase were chosen."""
    line = f"y axis {o.y_axis} ({o.y_axis_source}"
    if o.y_axis_source == "fitted":
        line += ": probes converged " + ", ".join(f"{k} {v}" for k, v in o.converged.items())
    line += f"); field phase at frame 0 {o.field_phase_deg:.4g} deg ({o.phase_source}"
    if o.phase_source == "fitted":
        line += f", +/- {o.phase_err_deg:.2g} deg; {AMBIGUITY}"
    elif o.phase_source == "calibrated":
        line += f" by calibrate --tracks, +/- {o.phase_err_deg:.2g} deg"
    return line + ")"


def summary_lines(
    t: pd.DataFrame,
    skipped: list[Skipped],
    settings: TracksSettings,
    orientation: Orientation,
    warnings: list[str],
    wall_time_s: float,
) -> list[str]:
    """The lines ``mqr-discover tracks`` prints, from a result's table, skipped particles,
    settings, orientation, warnings and wall time."""
    counts = t["label"].value_counts()
    lines = [
        f"{len(t)} particle(s) analysed, {len(skipped)} skipped; labels: "
        + ", ".join(f"{name} {int(counts.get(name, 0))}" for name in LABEL_NAMES)
        + f" ({int(t['label_uncertain'].sum())} uncertain at this noise)"
    ]
    for s in skipped[:SKIPPED_SHOWN]:
        lines.append(f"  skipped particle {s.particle} ({s.n_frames} frames): {s.reason}")
    if len(skipped) > SKIPPED_SHOWN:
        lines.append(f"  ... and {len(skipped) - SKIPPED_SHOWN} more (see skipped.csv)")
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
    unknown = int(t["n_ep_unknown"].sum()) if "n_ep_unknown" in t else 0
    if unknown:
        lines.append(
            f"ep unknown (negative or missing: trackpy's background above the signal) for "
            f"{unknown} of {int(t['n_frames'].sum())} positions of the particles analysed; "
            "their noise is the median of the known ep, or the track's own estimate"
        )
    cut = t["n_merged_cut"].to_numpy() if "n_merged_cut" in t else np.zeros(0)
    if np.any(cut > 0):
        lines.append(
            f"{int(np.sum(cut > 0))} particle(s) cut at merged spots (brighter than "
            f"--merged-mass x their median: two rollers in one spot), their longest piece "
            f"analysed ({int(cut.sum())} positions left out)"
        )
    lines.append(orientation_line(orientation))
    if "converged" in t:
        ok = t["converged"].to_numpy(bool)
        agree = (t["predicted_label"] == t["label"]).to_numpy(bool)
        budget = int(t["fit_over_budget"].sum())
        lines.append(
            f"inference: {int(ok.sum())}/{len(t)} converged (rms <= "
            f"{settings.fit.converged_factor:g} x noise), median rms "
            f"{float(np.median(t['rms_um'])):.3g} um; predicted label = measured label for "
            f"{int(agree[ok].sum())}/{int(ok.sum())} converged"
            + (f"; {budget} stopped at the time budget" if budget else "")
        )
    lines.extend(f"warning: {w}" for w in warnings)
    lines.append(f"wall time {wall_time_s:.1f} s")
    return lines


def manifest(
    t: pd.DataFrame,
    skipped: list[Skipped],
    settings: TracksSettings,
    params: RollerParameters,
    orientation: Orientation,
    warnings: list[str],
    source: str | None,
    wall_time_s: float,
    provenance: dict[str, Any],
    table_digest: str | None = None,
) -> dict[str, Any]:
    """The content of ``manifest.json`` (JSON types; non-finite numbers are written as null);
    ``provenance`` (``version``, ``created_utc``, ``environment``) is the run's, taken when it
    ran, so that this stays a function of its arguments."""
    out: dict[str, Any] = {
        "kind": "mqr-discover tracks",
        "version": provenance["version"],
        "created_utc": provenance["created_utc"],
        "source": source,
        "table_digest": table_digest,
        "parameters": dataclasses.asdict(params),
        "environment": provenance["environment"],
        "settings": dataclasses.asdict(settings),
        "orientation": orientation.to_dict(),
        "label_interval_s": LABEL_INTERVAL_S,
        "n_analysed": len(t),
        "n_skipped": len(skipped),
        "skipped": [dataclasses.asdict(s) for s in skipped],
        "label_counts": {n: int((t["label"] == n).sum()) for n in LABEL_NAMES},
        "n_uncertain": int(t["label_uncertain"].sum()),
        "n_ep_unknown": int(t["n_ep_unknown"].sum()) if "n_ep_unknown" in t else 0,
        "n_merged_cut": int(t["n_merged_cut"].sum()) if "n_merged_cut" in t else 0,
        "noise_sources": {str(k): int(v) for k, v in t["noise_source"].value_counts().items()},
        "warnings": list(warnings),
        "wall_time_s": wall_time_s,
    }
    if "converged" in t:
        out["n_converged"] = int(t["converged"].sum())
        out["median_rms_um"] = float(np.median(t["rms_um"]))
        out["n_time_budget"] = int(t["fit_over_budget"].sum())
    return out
