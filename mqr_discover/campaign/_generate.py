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
    Provenance,
    RollerParameters,
    SimulationResult,
    SimulationSettings,
    atomic_directory,
    check_field,
    label_counts,
    merge_label_counts,
    new_manifest,
    read_initial_conditions,
    rollers_frame,
    simulate,
    simulate_trajectories,
    trajectories_frame,
)

from .._dataset import Dataset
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


@dataclass(frozen=True)
class _Plan:
    """What a campaign simulates: its batches of rollers and where they come from."""

    n_rollers: int
    batches: Iterator[InitialConditions]
    design: CampaignDesign | None
    seed: int | None


def _plan(
    preset: Preset,
    params: RollerParameters,
    initial_conditions: str | os.PathLike[str] | InitialConditions | None,
    seed: int,
) -> _Plan:
    if initial_conditions is None:
        design = preset.design
        return _Plan(design.n_rollers, _campaign_batches(design, seed), design, seed)
    given = (
        initial_conditions
        if isinstance(initial_conditions, InitialConditions)
        else read_initial_conditions(initial_conditions, params)
    )
    check_field(given, params)
    batches = (given.take(slice(i, i + BATCH_ROLLERS)) for i in range(0, len(given), BATCH_ROLLERS))
    return _Plan(len(given), batches, None, None)


def _simulate_batch(
    initial: InitialConditions,
    preset: Preset,
    params: RollerParameters,
    n_threads: int | None,
    progress: Callable[[int], object] | None,
) -> SimulationResult:
    """Labels of a batch, and the trajectories of its examples (:func:`select_examples`)."""
    result = simulate(initial, params, preset.settings, n_threads=n_threads, progress=progress)
    keep = select_examples(result, preset.keep_per_frequency)
    if len(keep) == 0:
        return result
    trajectories = simulate_trajectories(
        initial.take(np.isin(initial.roller_id, keep)),
        params,
        preset.settings,
        trajectory_interval_s=preset.trajectory_interval_s,
    )
    return dataclasses.replace(result, trajectories=trajectories)


def _provenance(
    preset: Preset,
    initial_conditions: str | os.PathLike[str] | InitialConditions | None,
    command: str | None,
) -> Provenance:
    source = None
    if isinstance(initial_conditions, InitialConditions):
        source = "<in memory>"
    elif initial_conditions is not None:
        source = str(initial_conditions)
    return Provenance(
        command=command,
        preset=preset.name,
        keep_per_frequency=preset.keep_per_frequency,
        initial_conditions=source,
    )


def simulate_campaign(
    preset: Preset,
    *,
    params: RollerParameters | None = None,
    initial_conditions: str | os.PathLike[str] | InitialConditions | None = None,
    seed: int = 0,
    n_threads: int | None = None,
) -> Dataset:
    """Simulate a campaign in memory: the same rollers, labels and trajectories as
    :func:`generate` writes, as a :class:`~mqr_discover.Dataset` (``save`` writes it).

    Parameters are those of :func:`generate`; meant for campaigns that fit in memory.
    """
    params = params or RollerParameters()
    plan = _plan(preset, params, initial_conditions, seed)
    writer = _MemoryWriter()
    start = time.perf_counter()
    for initial in plan.batches:
        writer.add(_simulate_batch(initial, preset, params, n_threads, None))
    settings = preset.settings
    manifest = new_manifest(
        params,
        settings,
        writer.counts.to_dict(orient="records"),
        n_rollers=plan.n_rollers,
        seed=plan.seed,
        design=plan.design,
        trajectory_interval_s=(preset.trajectory_interval_s or settings.sample_interval_s)
        if writer.n_trajectories
        else None,
        n_trajectories=writer.n_trajectories,
        wall_time_s=round(time.perf_counter() - start, 3),
        provenance=_provenance(preset, initial_conditions, None),
    )
    return Dataset(manifest=manifest, rollers=writer.rollers(), trajectories=writer.trajectories())


class _MemoryWriter:
    """Collects batches like :class:`~reference_model.DatasetWriter`, in memory."""

    def __init__(self) -> None:
        self._rollers: list[pd.DataFrame] = []
        self._trajectories: list[pd.DataFrame] = []
        self._counts: list[pd.DataFrame] = []
        self.n_trajectories = 0

    def add(self, result: SimulationResult) -> None:
        rollers = rollers_frame(result)
        rollers["label"] = rollers["label"].astype(str)
        self._rollers.append(rollers)
        self._counts.append(label_counts(result))
        if result.trajectories is not None and len(result.trajectories.roller_id):
            self._trajectories.append(trajectories_frame(result.trajectories))
            self.n_trajectories += len(result.trajectories.roller_id)

    @property
    def counts(self) -> pd.DataFrame:
        return merge_label_counts(self._counts)

    def rollers(self) -> pd.DataFrame:
        return pd.concat(self._rollers, ignore_index=True)

    def trajectories(self) -> pd.DataFrame | None:
        return pd.concat(self._trajectories, ignore_index=True) if self._trajectories else None


def generate(
    out: str | os.PathLike[str],
    preset: Preset,
    *,
    params: RollerParameters | None = None,
    initial_conditions: str | os.PathLike[str] | InitialConditions | None = None,
    seed: int = 0,
    n_threads: int | None = None,
    force: bool = False,
    progress: bool = False,
    command: str | None = None,
) -> GenerateSummary:
    """Simulate a campaign and write its dataset directory atomically.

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
    initial_conditions : path or InitialConditions, optional
        Rollers to simulate instead of the preset's random design: a CSV or Parquet file
        (columns of :data:`reference_model.INITIAL_CONDITION_COLUMNS`) or the object itself.
    seed : int
        Seed of the random design (not used with ``initial_conditions``).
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
    if out.exists() and not force:
        raise FileExistsError(f"{out} already exists (use --force to replace it)")
    params = params or RollerParameters()
    settings: SimulationSettings = preset.settings
    plan = _plan(preset, params, initial_conditions, seed)
    # Import matplotlib while the (GIL-free) kernels run: it takes most of a second.
    warm_up = threading.Thread(target=_import_matplotlib, daemon=True)
    kept: list[pd.DataFrame] = []
    wall = 0.0
    with atomic_directory(out, force=force) as staging:
        writer = DatasetWriter(staging)
        with _progress_bar(progress, plan.n_rollers) as bar:
            for initial in plan.batches:
                if preset.keep_per_frequency > 0 and warm_up.ident is None:
                    warm_up.start()  # after sampling, which needs the GIL
                start = time.perf_counter()
                result = _simulate_batch(initial, preset, params, n_threads, bar)
                wall += time.perf_counter() - start
                rows = writer.add(result)
                if result.trajectories is not None:
                    kept.append(rows[rows["roller_id"].isin(result.trajectories.roller_id)])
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
            seed=plan.seed,
            design=plan.design,
            trajectory_interval_s=preset.trajectory_interval_s or settings.sample_interval_s,
            wall_time_s=round(wall, 3),
            provenance=_provenance(preset, initial_conditions, command),
        )
        counts = writer.counts
    return GenerateSummary(
        path=out,
        counts=counts,
        n_rollers=plan.n_rollers,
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
