"""Run a sweep (:func:`~mqr_discover.sweep.run_sweep`): serially, on an embedded Dask ``LocalCluster`` or on an
existing cluster; resumable, and the same whatever the scheduling."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reference_model import LABEL_NAMES

from .._io import InputError, utc_now
from ._execute import dask_client, run_distributed, run_serial, warm_up, workers_share_directory
from ._figure import phase_diagram, png_bytes
from ._grid import SweepGrid, read_grid
from ._points import check_steps
from ._result import SweepResult
from ._settings import SweepSettings
from ._store import (
    FIGURE,
    SUMMARY,
    Partition,
    SweepDirectory,
    open_sweep,
    table_bytes,
)
from ._summary import summary_frame

if TYPE_CHECKING:
    from distributed import Client


def run_sweep(
    grid: SweepGrid | str | os.PathLike[str],
    out: str | os.PathLike[str],
    settings: SweepSettings | None = None,
    *,
    client: Client | None = None,
    force: bool = False,
    progress: bool = False,
    command: str | None = None,
) -> SweepResult:
    """Simulate every grid point not yet finished in ``out``, then summarise the sweep.

    Each point is one task; its rollers are seeded by its (field, frequency) block (see
    :func:`~mqr_discover.sweep.point_initial_conditions`), so results do not depend on the
    executor, the number of workers or the order in which points finish. Each point's rows are
    written whole to ``out/points/point-NNNNNN.parquet`` as soon as it finishes and recorded,
    with their checksum, in ``out/ledger.jsonl``; rerunning after a crash, SIGKILL or Ctrl-C
    checks the finished points and simulates only the others. What a run that does not finish
    leaves is said in ``mqr_discover.sweep._store`` (and in the exception's note).

    Parameters
    ----------
    grid : SweepGrid or path
        The grid, or its TOML file (see :func:`~mqr_discover.sweep.read_grid`); a file is an
        input that ``out`` must not hold.
    out : path
        Sweep directory: created, or resumed if it holds this grid's sweep.
    settings : SweepSettings, optional
        Executor (serial, local cluster of N workers, a scheduler) and the figure.
    client : distributed.Client, optional
        Use this client (for tests and notebooks); overrides the scheduler, workers and serial.
    force : bool
        Replace an ``out`` that holds a sweep (of this or another grid) or another output of
        mqr-discover: the new sweep is built aside and replaces it only once complete.
    progress : bool
        Show a progress bar over the points on stderr, with rollers per second.
    command : str, optional
        The command line, recorded in the manifest.

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        A bad grid (file or values), a point the simulator refuses (checked before anything
        runs), a scheduler that does not answer, or an ``out`` that cannot be used (another
        grid's sweep, an input of this run, another run working in it).
    FileExistsError
        ``out`` exists and is not a sweep directory (without ``force``).
    """
    start = time.perf_counter()
    settings = settings or SweepSettings()
    source = None if isinstance(grid, SweepGrid) else Path(grid)
    if source is not None:
        grid = read_grid(source)
    assert isinstance(grid, SweepGrid)
    points = grid.points()
    try:
        check_steps(grid, points)
    except InputError as exc:
        raise InputError(f"{source}: {exc}" if source is not None else str(exc)) from None
    run_record: dict[str, Any] = {"started_utc": utc_now(), "command": command}
    with open_sweep(out, grid, force=force, input_paths=[source]) as sweep:
        todo = [p for p in points if p.point_id not in sweep.finished]
        skipped = len(points) - len(todo)
        with ExitStack() as stack:
            executor, results = _executor(stack, sweep, grid, todo, settings, client)
            if todo and sweep.manifest.get("status") != "running":  # being repaired
                sweep.manifest["status"] = "running"
                sweep.write_manifest()
            t0 = time.perf_counter()
            _record_all(sweep, grid, results, len(todo), skipped, progress=progress)
            compute = time.perf_counter() - t0
        table = summary_frame(grid, sweep.finished)
        sweep.write_file(SUMMARY, table_bytes(table))
        if settings.figure:
            sweep.write_file(FIGURE, png_bytes(phase_diagram(table, grid)))
        run_record.update(
            finished_utc=utc_now(),
            executor=executor,
            points_computed=len(todo),
            points_skipped=skipped,
            points_recomputed=[pid for pid, _ in sweep.rejected],
            compute_time_s=compute,
            wall_time_s=time.perf_counter() - start,
        )
        sweep.manifest["runs"].append(run_record)
        sweep.manifest.update(
            status="complete",
            counts={name: int(table[f"n_{name}"].sum()) for name in LABEL_NAMES},
        )
        sweep.write_manifest()
    return SweepResult(
        path=sweep.out,
        table=table,
        manifest=sweep.manifest,
        n_points=grid.n_points,
        n_computed=len(todo),
        n_skipped=skipped,
        rejected=tuple(sweep.rejected),
        n_rollers_computed=len(todo) * grid.rollers_per_point,
        compute_time_s=compute,
        wall_time_s=time.perf_counter() - start,
        figure=sweep.out / FIGURE if settings.figure else None,
        executor=executor,
    )


def _executor(
    stack: ExitStack,
    sweep: SweepDirectory,
    grid: SweepGrid,
    todo: list[Any],
    settings: SweepSettings,
    client: Client | None,
) -> tuple[str, Iterator[tuple[Partition, bytes | None]]]:
    """The executor's description and the stream of finished points it yields."""
    if not todo:
        return "nothing to do", iter(())
    if settings.serial and client is None:
        return "serial", run_serial(grid, todo)
    executor, active = stack.enter_context(
        dask_client(
            client,
            settings.scheduler,
            settings.workers,
            len(todo),
            timeout_s=settings.connect_timeout_s,
        )
    )
    active.run(warm_up, grid.scheme)
    shared = workers_share_directory(active, sweep.points_dir)
    executor += ", workers write the partitions" if shared else ", partitions written here"
    target = str(sweep.points_dir.resolve()) if shared else None
    return executor, run_distributed(active, grid, todo, target)


def _record_all(
    sweep: SweepDirectory,
    grid: SweepGrid,
    results: Iterator[tuple[Partition, bytes | None]],
    total: int,
    skipped: int,
    *,
    progress: bool,
) -> None:
    """Write (if a worker did not) and record each finished point, with a progress bar."""
    from tqdm import tqdm

    desc = f"sweep: {grid.n_points} points x {grid.rollers_per_point} rollers"
    if skipped:
        desc += f" ({skipped} already done)"
    bar = tqdm(total=total, unit="point", disable=not progress, desc=desc, dynamic_ncols=True)
    t0 = time.perf_counter()
    with bar:
        for n, (partition, data) in enumerate(results, start=1):
            sweep.record(partition, data)
            rate = n * grid.rollers_per_point / max(time.perf_counter() - t0, 1e-9)
            bar.set_postfix_str(f"{rate:,.0f} rollers/s", refresh=False)
            bar.update(1)
