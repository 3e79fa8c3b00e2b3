"""``mqr-discover generate``: run a campaign (or given rollers) and write the dataset directory."""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from reference_model import (
    CampaignDesign,
    DatasetWriter,
    InitialConditions,
    Label,
    RollerParameters,
    SimulationResult,
    SimulationSettings,
    atomic_directory,
    check_output,
    read_initial_conditions,
    simulate,
    simulate_trajectories,
)

from ._presets import Preset


@dataclass(frozen=True)
class GenerateSummary:
    """What ``generate`` wrote.

    Attributes
    ----------
    path : Path
        The dataset directory.
    counts : DataFrame
        Label counts per (field, frequency) with the anomalous percentage.
    n_rollers : int
    wall_time_s : float
        Simulation wall time [s].
    figure : Path or None
        The example-trajectory figure, if trajectories were kept.
    """

    path: Path
    counts: pd.DataFrame
    n_rollers: int
    wall_time_s: float
    figure: Path | None


def select_examples(result: SimulationResult, per_block: int) -> np.ndarray:
    """Roller ids to keep: per (field, frequency) block up to ⌈K/2⌉ anomalous, the rest regular.

    Anomalous rollers are rare, so a random choice would seldom show one. The anomalous ones
    that turn most (largest mean turning angle) are taken, as the clearest examples; regular
    ones by lowest id; straight ones fill up last. The choice is reproducible.
    """
    if per_block <= 0:
        return np.zeros(0, dtype=np.int64)
    ic = result.initial
    chosen = []
    blocks = pd.DataFrame({"b": ic.field_mT, "f": ic.frequency_hz}).groupby(["b", "f"]).indices
    for idx in blocks.values():
        idx = idx[np.argsort(ic.roller_id[idx], kind="stable")]
        labels = result.label[idx]
        anomalous = idx[labels == Label.ANOMALOUS]
        strongest = np.argsort(-result.mean_turning_deg[anomalous], kind="stable")
        anomalous = anomalous[strongest][: math.ceil(per_block / 2)]
        rest = np.concatenate([idx[labels == Label.REGULAR], idx[labels == Label.STRAIGHT]])
        chosen.append(np.concatenate([anomalous, rest[: per_block - len(anomalous)]]))
    return np.sort(ic.roller_id[np.concatenate(chosen)])


#: Rollers simulated and written per batch: bounds memory whatever the campaign size.
BATCH_ROLLERS = 250_000


def generate(
    out: str | os.PathLike[str],
    preset: Preset,
    *,
    params: RollerParameters | None = None,
    initial_conditions: str | os.PathLike[str] | None = None,
    seed: int = 0,
    n_threads: int | None = None,
    force: bool = False,
    progress: bool = False,
    command: str | None = None,
) -> GenerateSummary:
    """Simulate a campaign and write its dataset directory (DESIGN §4) atomically.

    The campaign is simulated and written in batches of whole (field, frequency) blocks
    (:data:`BATCH_ROLLERS`), so memory does not grow with the number of rollers.

    Parameters
    ----------
    out : path
        Dataset directory to create.
    preset : Preset
        Design, settings and trajectories to keep (see :data:`~mqr_discover.PRESETS`).
    params : RollerParameters, optional
        Model parameters; defaults to the calibrated ones.
    initial_conditions : path, optional
        CSV or Parquet of rollers to simulate instead of the preset's random design.
    seed : int
        Seed of the random design (ignored with ``initial_conditions``).
    n_threads : int, optional
        Worker threads (default: all cores); results do not depend on it.
    force : bool
        Replace an existing ``out``.
    progress : bool
        Show a progress bar on stderr.
    command : str, optional
        The command line that asked for this run, recorded in the manifest.

    Returns
    -------
    GenerateSummary
    """
    out = Path(out)
    check_output(out, force=force, input_paths=[initial_conditions])
    params = params or RollerParameters()
    settings: SimulationSettings = preset.settings
    design: CampaignDesign | None = None
    if initial_conditions is not None:
        given = read_initial_conditions(initial_conditions, params)
        n_total = len(given)
        batches: Iterator[InitialConditions] = (
            given.take(slice(i, i + BATCH_ROLLERS)) for i in range(0, n_total, BATCH_ROLLERS)
        )
    else:
        design = preset.design
        n_total = design.n_rollers
        batches = _campaign_batches(design, seed)
    # Import matplotlib while the (GIL-free) kernels run: it takes most of a second.
    warm_up = threading.Thread(target=_import_matplotlib, daemon=True)
    kept: list[pd.DataFrame] = []
    wall = 0.0
    with atomic_directory(out, force=force, input_paths=[initial_conditions]) as staging:
        writer = DatasetWriter(staging)
        with _progress_bar(progress, n_total) as bar:
            for initial in batches:
                if preset.keep_per_frequency > 0 and warm_up.ident is None:
                    warm_up.start()  # after sampling, which needs the GIL
                start = time.perf_counter()
                result = simulate(initial, params, settings, n_threads=n_threads, progress=bar)
                keep = select_examples(result, preset.keep_per_frequency)
                if len(keep):
                    trajectories = simulate_trajectories(
                        initial.take(np.isin(initial.roller_id, keep)),
                        params,
                        settings,
                        trajectory_interval_s=preset.trajectory_interval_s,
                    )
                    result = dataclasses.replace(result, trajectories=trajectories)
                wall += time.perf_counter() - start
                rows = writer.add(result)
                if len(keep):
                    kept.append(rows[rows["roller_id"].isin(keep)])
        writer.close()
        figure = None
        if writer.n_trajectories:
            warm_up.join()
            from ._figures import plot_example_trajectories

            figure = staging / "trajectories.png"
            plot_example_trajectories(
                pd.read_parquet(staging / "trajectories.parquet"), pd.concat(kept), figure
            )
        writer.manifest(
            params,
            settings,
            seed=None if design is None else seed,
            design=design,
            trajectory_interval_s=preset.trajectory_interval_s or settings.sample_interval_s,
            wall_time_s=round(wall, 3),
            extra={
                "command": command,
                "preset": preset.name,
                "keep_per_frequency": preset.keep_per_frequency,
                "initial_conditions": None
                if initial_conditions is None
                else str(initial_conditions),
            },
        )
        counts = writer.counts
    return GenerateSummary(
        path=out,
        counts=counts,
        n_rollers=n_total,
        wall_time_s=wall,
        figure=None if figure is None else out / figure.name,
    )


def _campaign_batches(design: CampaignDesign, seed: int) -> Iterator[InitialConditions]:
    """Whole (field, frequency) blocks grouped into batches of about BATCH_ROLLERS rollers."""
    per_batch = max(1, BATCH_ROLLERS // design.n_per_frequency)
    n_blocks = len(design.blocks)
    for first in range(0, n_blocks, per_batch):
        yield InitialConditions.concatenate(
            [design.sample_block(seed, k) for k in range(first, min(first + per_batch, n_blocks))]
        )


@contextmanager
def _progress_bar(show: bool, total: int) -> Iterator[Callable[[int], object] | None]:
    if not show:
        yield None
        return
    from tqdm.auto import tqdm

    with tqdm(total=total, unit="roller", unit_scale=True, desc="simulating") as bar:
        yield bar.update


def _import_matplotlib() -> None:
    import matplotlib

    matplotlib.use("Agg")
    importlib.import_module("matplotlib.pyplot")


def format_counts(counts: pd.DataFrame) -> str:
    """The per-frequency label table printed at the end of ``generate``."""
    table = counts.copy()
    total = table[["regular", "anomalous", "straight", "total"]].sum()
    show_field = table["field_mT"].nunique() > 1
    lines = []
    head = f"{'B0 [mT]':>8} " if show_field else ""
    head += (
        f"{'f [Hz]':>7} {'regular':>9} {'anomalous':>10} {'straight':>9} {'total':>8} {'anom %':>7}"
    )
    lines.append(head)
    for row in table.itertuples(index=False):
        line = f"{row.field_mT:8.2f} " if show_field else ""
        line += (
            f"{row.frequency_hz:7.2f} {row.regular:9d} {row.anomalous:10d} {row.straight:9d} "
            f"{row.total:8d} {row.anomalous_pct:7.2f}"
        )
        lines.append(line)
    pct = 100.0 * total["anomalous"] / total["total"]
    line = f"{'':8} " if show_field else ""
    line += (
        f"{'all':>7} {total['regular']:9d} {total['anomalous']:10d} {total['straight']:9d} "
        f"{total['total']:8d} {pct:7.2f}"
    )
    lines.append(line)
    return "\n".join(lines)
