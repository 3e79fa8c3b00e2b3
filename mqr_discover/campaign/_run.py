"""``mqr-discover generate``: run a campaign (or given rollers) and write the dataset directory."""

from __future__ import annotations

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
    LABEL_NAMES,
    CampaignDesign,
    InitialConditions,
    InputError,
    Label,
    Provenance,
    RollerParameters,
    SimulationResult,
    SimulationSettings,
    Trajectories,
    check_field,
    check_step,
    label_counts,
    merge_label_counts,
    rollers_frame,
    simulate,
    simulate_trajectories,
    trajectories_frame,
)

from .._dataset import Dataset, DatasetWriter, new_manifest
from .._inputs import read_initial_conditions
from .._io import atomic_directory, check_output
from .._resources import check_memory
from ._result import GenerateSummary
from ._settings import Preset


def select_examples(result: SimulationResult, per_block: int) -> np.ndarray:
    """Roller ids to keep: per (field, frequency) block up to ⌈K/2⌉ anomalous, the rest regular.

    Anomalous rollers are rare, so a random choice would seldom show one. The anomalous ones
    that turn most (largest mean turning angle) are taken, as the clearest examples; regular
    ones by lowest id; straight ones fill up last. The choice is reproducible.
    """
    ic = result.initial
    return _choose(
        ic.roller_id, ic.field_mT, ic.frequency_hz, result.label, result.mean_turning_deg, per_block
    )


def _choose(
    roller_id: np.ndarray,
    field_mT: np.ndarray,
    frequency_hz: np.ndarray,
    label: np.ndarray,
    turning_deg: np.ndarray,
    per_block: int,
) -> np.ndarray:
    """:func:`select_examples` on arrays. The choice over a whole block is also the choice
    over the union of the choices of its parts, so a block split over batches keeps the
    same rollers."""
    if per_block <= 0:
        return np.zeros(0, dtype=np.int64)
    chosen = []
    blocks = pd.DataFrame({"b": field_mT, "f": frequency_hz}).groupby(["b", "f"]).indices
    for idx in blocks.values():
        idx = idx[np.argsort(roller_id[idx], kind="stable")]
        labels = label[idx]
        anomalous = idx[labels == Label.ANOMALOUS]
        strongest = np.argsort(-turning_deg[anomalous], kind="stable")
        anomalous = anomalous[strongest][: math.ceil(per_block / 2)]
        rest = np.concatenate([idx[labels == Label.REGULAR], idx[labels == Label.STRAIGHT]])
        chosen.append(np.concatenate([anomalous, rest[: per_block - len(anomalous)]]))
    return np.sort(roller_id[np.concatenate(chosen)])


def _examples(candidates: list[pd.DataFrame], per_block: int) -> pd.DataFrame:
    """The rows of the rollers to keep, chosen among each batch's :func:`select_examples`."""
    if not candidates:
        return pd.DataFrame()
    rows = pd.concat(candidates, ignore_index=True)
    codes = pd.Categorical(rows["label"].astype(str), categories=list(LABEL_NAMES)).codes
    keep = _choose(
        rows["roller_id"].to_numpy(np.int64),
        rows["field_mT"].to_numpy(np.float64),
        rows["frequency_hz"].to_numpy(np.float64),
        np.asarray(codes),
        rows["mean_turning_deg"].to_numpy(np.float64),
        per_block,
    )
    return rows[rows["roller_id"].isin(keep)]


def _fastest(design: CampaignDesign) -> InitialConditions:
    """A roller that turns at least as fast as any the design can draw (largest v0, |m0|, B0)."""
    return InitialConditions.from_arrays(
        frequency_hz=0.0,
        m0_Am2=[[0.0, 0.0, design.moment_range_Am2[1]]],
        v0_um_s=design.speed_range_um_s[1],
        psi_deg=0.0,
        field_mT=max(design.fields_mT),
    )


def _initial_of(rows: pd.DataFrame) -> InitialConditions:
    """The initial conditions of ``rollers.parquet`` rows (stored exactly as simulated)."""
    return InitialConditions.from_arrays(
        frequency_hz=rows["frequency_hz"].to_numpy(np.float64),
        field_mT=rows["field_mT"].to_numpy(np.float64),
        m0_Am2=rows[["m0_x_Am2", "m0_y_Am2", "m0_z_Am2"]].to_numpy(np.float64),
        v0_um_s=rows["v0_um_s"].to_numpy(np.float64),
        psi_deg=rows["psi_deg"].to_numpy(np.float64),
        roller_id=rows["roller_id"].to_numpy(np.int64),
    )


#: Largest seed: manifests are read back with integers of at most 20 digits, and grids (TOML)
#: hold int64.
MAX_SEED = 2**63 - 1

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
    """The batches to simulate, checked against the step guard before any work starts."""
    settings = preset.settings
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise InputError(f"the seed must be a whole number from 0 to 2^63 - 1, got {seed!r:.25}")
    if initial_conditions is None:
        design = preset.for_parameters(params).design
        kept = len(design.frequencies_hz) * len(design.fields_mT)
        _check_trajectory_memory(
            preset, kept * min(preset.keep_per_frequency, design.n_per_frequency)
        )
        check_step(_fastest(design), params, settings, name="the design's fastest-turning roller")
        return _Plan(design.n_rollers, _campaign_batches(design, seed), design, seed)
    given = (
        initial_conditions
        if isinstance(initial_conditions, InitialConditions)
        else read_initial_conditions(initial_conditions, params)
    )
    if preset.keep_per_frequency:
        block = (
            pd.Series(given.frequency_hz).astype(str) + "/" + pd.Series(given.field_mT).astype(str)
        )
        sizes = block.value_counts().to_numpy()
        _check_trajectory_memory(preset, int(np.minimum(sizes, preset.keep_per_frequency).sum()))
    check_field(given, params)
    check_step(given, params, settings)
    batches = (given.take(slice(i, i + BATCH_ROLLERS)) for i in range(0, len(given), BATCH_ROLLERS))
    return _Plan(len(given), batches, None, None)


#: Memory one kept trajectory row takes [bytes]: the simulated array, its table and the
#: Parquet writer's buffers (the 13 float64 columns of ``trajectories.parquet`` each).
BYTES_PER_TRAJECTORY_ROW = 3 * 13 * 8


def _check_trajectory_memory(preset: Preset, n_kept: int) -> None:
    """The kept trajectories are simulated in one array: refuse them before any work when
    they would not fit (a long duration at a short interval)."""
    if n_kept:
        check_memory(
            float(n_kept) * preset.trajectory_rows(),
            BYTES_PER_TRAJECTORY_ROW,
            what=f"trajectory rows ({n_kept} trajectories of {preset.trajectory_rows():,} rows)",
            option="--keep-trajectories / --trajectory-interval / --duration",
        )


def _example_trajectories(
    candidates: list[pd.DataFrame], preset: Preset, params: RollerParameters
) -> tuple[pd.DataFrame, Trajectories | None]:
    """The example rollers chosen over whole blocks (:func:`select_examples`), and their
    trajectories, recomputed with the same arithmetic as the labels."""
    kept = _examples(candidates, preset.keep_per_frequency)
    if len(kept) == 0:
        return kept, None
    trajectories = simulate_trajectories(
        _initial_of(kept),
        params,
        preset.settings,
        trajectory_interval_s=preset.trajectory_interval_s,
    )
    return kept, trajectories


def _candidates(result: SimulationResult, rows: pd.DataFrame, per_block: int) -> pd.DataFrame:
    """This batch's example candidates (a block split over batches keeps the same choice)."""
    return rows[rows["roller_id"].isin(select_examples(result, per_block))]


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


def _input_paths(
    initial_conditions: str | os.PathLike[str] | InitialConditions | None,
) -> list[str | os.PathLike[str]]:
    if initial_conditions is None or isinstance(initial_conditions, InitialConditions):
        return []
    return [initial_conditions]


def simulate_campaign(
    preset: Preset,
    *,
    params: RollerParameters | None = None,
    initial_conditions: str | os.PathLike[str] | InitialConditions | None = None,
    seed: int = 0,
    n_threads: int | None = None,
) -> Dataset:
    """Simulate a campaign in memory: the same rollers, labels and trajectories as
    :func:`~mqr_discover.campaign.generate` writes, as a :class:`~mqr_discover.Dataset` (``save`` writes it).

    Parameters are those of :func:`~mqr_discover.campaign.generate`; meant for campaigns that fit in memory.
    """
    params = params or RollerParameters()
    settings = preset.settings
    plan = _plan(preset, params, initial_conditions, seed)
    rollers, counts, candidates = [], [], []
    start = time.perf_counter()
    for initial in plan.batches:
        result = simulate(initial, params, settings, n_threads=n_threads)
        rows = rollers_frame(result)
        rows["label"] = rows["label"].astype(str)
        rollers.append(rows)
        counts.append(label_counts(result))
        candidates.append(_candidates(result, rows, preset.keep_per_frequency))
    _, trajectories = _example_trajectories(candidates, preset, params)
    n_trajectories = 0 if trajectories is None else len(trajectories.roller_id)
    manifest = new_manifest(
        params,
        settings,
        merge_label_counts(counts).to_dict(orient="records"),
        n_rollers=plan.n_rollers,
        seed=plan.seed,
        design=plan.design,
        trajectory_interval_s=(preset.trajectory_interval_s or settings.sample_interval_s)
        if n_trajectories
        else None,
        n_trajectories=n_trajectories,
        wall_time_s=round(time.perf_counter() - start, 3),
        provenance=_provenance(preset, initial_conditions, None),
    )
    return Dataset(
        manifest=manifest,
        rollers=pd.concat(rollers, ignore_index=True),
        trajectories=None if trajectories is None else trajectories_frame(trajectories),
    )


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

    The campaign is simulated and written in batches of about ``BATCH_ROLLERS`` rollers
    (small (field, frequency) blocks grouped, large ones split), so memory does not grow with
    the number of rollers.

    Parameters
    ----------
    out : path
        Dataset directory to create.
    preset : Preset
        Design, settings and trajectories to keep (see :data:`~mqr_discover.campaign.PRESETS`).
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
        Replace an existing ``out`` that this tool wrote.
    progress : bool
        Show a progress bar on stderr.
    command : str, optional
        The command line that asked for this run, recorded in the manifest.

    Returns
    -------
    GenerateSummary
    """
    out = Path(out)
    inputs = _input_paths(initial_conditions)
    check_output(out, force=force, input_paths=inputs)
    params = params or RollerParameters()
    settings: SimulationSettings = preset.settings
    plan = _plan(preset, params, initial_conditions, seed)
    # Import matplotlib while the (GIL-free) kernels run: it takes most of a second.
    warm_up = threading.Thread(target=_import_matplotlib, daemon=True)
    candidates: list[pd.DataFrame] = []
    wall = 0.0
    with atomic_directory(out, force=force, input_paths=inputs) as staging:
        writer = DatasetWriter(staging)
        with _progress_bar(progress, plan.n_rollers) as bar:
            for initial in plan.batches:
                if preset.keep_per_frequency > 0 and warm_up.ident is None:
                    warm_up.start()  # after sampling, which needs the GIL
                start = time.perf_counter()
                result = simulate(initial, params, settings, n_threads=n_threads, progress=bar)
                wall += time.perf_counter() - start
                rows = writer.add(result)
                candidates.append(_candidates(result, rows, preset.keep_per_frequency))
        start = time.perf_counter()
        kept, trajectories = _example_trajectories(candidates, preset, params)
        wall += time.perf_counter() - start
        if trajectories is not None:
            writer.add_trajectories(trajectories)
        writer.close()
        from ..modes._report import write_mode_outputs

        write_mode_outputs(staging, params, settings, model=_model_name(params))
        figure = None
        if writer.n_trajectories:
            warm_up.join()
            from ._figure import plot_example_trajectories

            figure = staging / "trajectories.png"
            plot_example_trajectories(
                pd.read_parquet(staging / "trajectories.parquet"), kept, figure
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


def _model_name(params: RollerParameters) -> str:
    """A campaign's name in ``modes_comparison.json``: its mobilities."""
    return f"mu_r {params.mu_r:.3g}, mu_perp {params.mu_perp:.3g}, mu_t {params.mu_t:.3g}"


def _campaign_batches(design: CampaignDesign, seed: int) -> Iterator[InitialConditions]:
    """The campaign in roller-id order, in batches of at most about BATCH_ROLLERS rollers:
    small (field, frequency) blocks are grouped, large ones split (drawn in parts, which gives
    the same rollers as drawing them whole)."""
    parts: list[InitialConditions] = []
    size = 0
    n = design.n_per_frequency
    for k in range(len(design.blocks)):
        for start in range(0, n, BATCH_ROLLERS):
            stop = min(start + BATCH_ROLLERS, n)
            if size and size + stop - start > BATCH_ROLLERS:
                yield InitialConditions.concatenate(parts)
                parts, size = [], 0
            parts.append(design.sample_block(seed, k, start, stop))
            size += stop - start
    if parts:
        yield InitialConditions.concatenate(parts)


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
