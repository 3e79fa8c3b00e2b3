"""Run a sweep: serially, on an embedded Dask ``LocalCluster`` or on an existing cluster."""

from __future__ import annotations

import itertools
import os
import signal
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from reference_model import LABEL_NAMES, InitialConditions, default_threads, simulate

from ._grid import Point, SweepGrid
from ._points import simulate_point
from ._store import (
    FIGURE,
    MANIFEST,
    POINTS,
    SUMMARY,
    finished_points,
    now_utc,
    prepare,
    read_labels,
    write_json,
    write_parquet,
)
from ._summary import partition_name, point_counts, summary_frame

if TYPE_CHECKING:
    from distributed import Client


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    path : Path
        The sweep directory.
    summary : DataFrame
        The table of ``summary.parquet`` (see :func:`~mqr_discover.sweep.summary_frame`).
    n_points : int
        Points in the grid.
    n_computed : int
        Points simulated by this run.
    n_skipped : int
        Points already finished by an earlier run, not simulated again.
    n_rollers_computed : int
        Rollers simulated by this run.
    compute_time_s : float
        Wall time from the first task submitted to the last partition written [s].
    wall_time_s : float
        Wall time of the whole run, cluster start and figure included [s].
    figure : Path or None
        ``phase_diagram.png``, or ``None`` if it was not drawn.
    executor : str
        ``"serial"``, ``"local cluster, N workers"`` or the scheduler address.
    """

    path: Path
    summary: pd.DataFrame
    n_points: int
    n_computed: int
    n_skipped: int
    n_rollers_computed: int
    compute_time_s: float
    wall_time_s: float
    figure: Path | None
    executor: str

    @property
    def rollers_per_s(self) -> float:
        """Rollers simulated per second of compute time by this run."""
        return self.n_rollers_computed / self.compute_time_s if self.compute_time_s > 0 else 0.0


def run_sweep(
    grid: SweepGrid,
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Client | None = None,
    serial: bool = False,
    force: bool = False,
    progress: bool = False,
    figure: bool = True,
    command: str | None = None,
) -> SweepResult:
    """Simulate every grid point not yet finished in ``out``, then summarise the sweep.

    Each point is one task; its rollers are seeded by its (field, frequency) block (see
    :func:`point_initial_conditions`), so results do not depend on the executor, the number of
    workers or the order in which points finish. Each point's rows are written atomically to
    ``out/points/point-NNNNNN.parquet`` as soon as it finishes; rerunning after a crash or
    Ctrl-C simulates only the missing points.

    Parameters
    ----------
    grid : SweepGrid
    out : path
        Sweep directory: created, or resumed if it holds this grid's sweep.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``). Default: an embedded
        ``LocalCluster``.
    workers : int, optional
        Worker processes of the embedded cluster (one thread each); default: the cores.
    client : distributed.Client, optional
        Use this client (for tests and notebooks); overrides ``scheduler`` and ``workers``.
    serial : bool
        Simulate the points one after the other in this process, without Dask.
    force : bool
        Start over in an ``out`` that holds a sweep (of this or another grid).
    progress : bool
        Show a progress bar over the points on stderr, with rollers per second.
    figure : bool
        Draw ``phase_diagram.png``.
    command : str, optional
        The command line, recorded in the manifest.

    Returns
    -------
    SweepResult

    Raises
    ------
    ValueError
        ``out`` holds another grid's sweep, or a worker rejected the input.
    FileExistsError
        ``out`` exists and is not a sweep directory.
    """
    start = time.perf_counter()
    out = Path(out)
    manifest = prepare(out, grid, force=force)
    done = finished_points(out, grid)
    todo = [p for p in grid.points() if p.point_id not in done]
    run_record: dict[str, Any] = {"started_utc": now_utc(), "command": command}
    with ExitStack() as stack:
        if serial or not todo:
            executor, results = ("serial" if todo else "nothing to do"), _serial(grid, todo)
            if todo:
                warm_up(grid.scheme)
        else:
            executor, active = stack.enter_context(_client(client, scheduler, workers))
            active.run(warm_up, grid.scheme)
            shared = workers_share_directory(active, out / POINTS)
            executor += ", workers write the partitions" if shared else ", partitions written here"
            target = str((out / POINTS).resolve()) if shared else None
            results = _distributed(active, grid, todo, target)
        t0 = time.perf_counter()
        _write_all(out, grid, todo, results, progress=progress, skipped=len(done))
        compute = time.perf_counter() - t0
    counts = {p.point_id: point_counts(read_labels(out, p.point_id)) for p in grid.points()}
    summary = summary_frame(grid, counts)
    write_parquet(out / SUMMARY, summary)
    figure_path = None
    if figure:
        from ._figure import phase_diagram

        figure_path = phase_diagram(summary, grid, out / FIGURE)
    run_record.update(
        finished_utc=now_utc(),
        executor=executor,
        points_computed=len(todo),
        points_skipped=len(done),
        compute_time_s=compute,
        wall_time_s=time.perf_counter() - start,
    )
    manifest["runs"].append(run_record)
    manifest.update(
        status="complete",
        counts={name: int(summary[f"n_{name}"].sum()) for name in LABEL_NAMES},
    )
    write_json(out / MANIFEST, manifest)
    return SweepResult(
        path=out,
        summary=summary,
        n_points=grid.n_points,
        n_computed=len(todo),
        n_skipped=len(done),
        n_rollers_computed=len(todo) * grid.rollers_per_point,
        compute_time_s=compute,
        wall_time_s=time.perf_counter() - start,
        figure=figure_path,
        executor=executor,
    )


def _write_all(
    out: Path,
    grid: SweepGrid,
    todo: list[Point],
    results: Iterator[tuple[Point, pd.DataFrame | None]],
    *,
    progress: bool,
    skipped: int,
) -> None:
    """Write each finished point's partition, with a progress bar over the points."""
    from tqdm import tqdm

    bar = tqdm(
        total=len(todo),
        unit="point",
        disable=not progress,
        desc=f"sweep ({skipped} of {grid.n_points} points already done)" if skipped else "sweep",
        dynamic_ncols=True,
    )
    t0 = time.perf_counter()
    with bar:
        for n, (point, frame) in enumerate(results, start=1):
            if frame is not None:
                write_parquet(
                    out / POINTS / partition_name(point.point_id), frame, grid.fingerprint
                )
            rate = n * grid.rollers_per_point / max(time.perf_counter() - t0, 1e-9)
            bar.set_postfix_str(f"{rate:,.0f} rollers/s", refresh=False)
            bar.update(1)


def _serial(grid: SweepGrid, todo: list[Point]) -> Iterator[tuple[Point, pd.DataFrame | None]]:
    for point in todo:
        yield point, simulate_point(grid, point, n_threads=default_threads())


def compute_point(grid: SweepGrid, point: Point, directory: str | None) -> pd.DataFrame | None:
    """The task of one point: simulate it; write its partition atomically into ``directory``
    (a path the worker sees) and return ``None``, or return the rows if ``directory`` is None."""
    frame = simulate_point(grid, point)
    if directory is None:
        return frame
    write_parquet(Path(directory) / partition_name(point.point_id), frame, grid.fingerprint)
    return None


def _sees(path: str, content: str) -> bool:
    try:
        return Path(path).read_text() == content
    except OSError:
        return False


def workers_share_directory(client: Client, directory: Path) -> bool:
    """Whether every worker sees ``directory`` as this process does (a probe file with a
    random content is written here and read back on every worker)."""
    probe = directory / f".probe-{uuid.uuid4().hex}.tmp"
    content = uuid.uuid4().hex
    probe.write_text(content)
    try:
        seen = client.run(_sees, str(probe.resolve()), content)
    finally:
        probe.unlink(missing_ok=True)
    return bool(seen) and all(seen.values())


def _distributed(
    client: Client, grid: SweepGrid, todo: list[Point], target: str | None
) -> Iterator[tuple[Point, pd.DataFrame | None]]:
    """Submit the points as tasks, at most a few per worker thread in flight, and yield each
    as it finishes. With a ``target`` directory the workers write the partitions there
    themselves; otherwise the rows travel back and are yielded for this process to write."""
    from distributed import as_completed

    threads = max(1, sum(client.nthreads().values()))
    token = uuid.uuid4().hex[:8]
    grid_future = client.scatter(grid, broadcast=True)
    pending = iter(todo)
    by_key: dict[str, Point] = {}

    def submit(point: Point) -> Any:
        key = f"mqr-sweep-point-{point.point_id:06d}-{token}"
        by_key[key] = point
        return client.submit(compute_point, grid_future, point, target, key=key, pure=False)

    queue = as_completed([submit(p) for p in itertools.islice(pending, 2 * threads)])
    for future in queue:
        frame = future.result()
        point = by_key.pop(future.key)
        future.release()
        nxt = next(pending, None)
        if nxt is not None:
            queue.add(submit(nxt))
        yield point, frame


def warm_up(scheme: str) -> None:
    """Load the compiled simulation kernels in this process (from Numba's on-disk cache) by
    simulating one roller for one label interval; later tasks then start at full speed."""
    from reference_model import SimulationSettings

    one = InitialConditions.from_arrays(
        frequency_hz=1.0, m0_Am2=[[1e-12, 0.0, 0.0]], v0_um_s=50.0, psi_deg=0.0
    )
    settings = SimulationSettings(scheme=scheme, duration_s=0.01)  # type: ignore[arg-type]
    simulate(one, settings=settings, n_threads=1)


@contextmanager
def _client(
    client: Client | None, scheduler: str | None, workers: int | None
) -> Iterator[tuple[str, Client]]:
    """The Dask client to use, and a description of it; starts (and stops) a LocalCluster."""
    if client is not None:
        yield f"client of {client.scheduler_info().get('address', '?')}", client
        return
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            remote = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise ValueError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from exc
        with remote:
            yield scheduler, remote
        return
    n = workers or default_threads()
    with _workers_ignore_ctrl_c():
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,  # heartbeat races at shutdown are not news
        )
    with cluster, Client(cluster) as local:
        yield f"local cluster, {n} worker{'s' if n != 1 else ''}", local


@contextmanager
def _workers_ignore_ctrl_c() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (they inherit it): Ctrl-C then interrupts
    only this process, which stops the cluster, instead of printing a traceback per worker."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
