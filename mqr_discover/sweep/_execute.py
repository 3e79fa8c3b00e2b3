"""Where the points run: in this process, on an embedded Dask ``LocalCluster`` or on a running
Dask cluster. Each yields ``(Partition, bytes or None)`` per point as it finishes: ``None`` when
a worker wrote the partition file itself."""

from __future__ import annotations

import itertools
import signal
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reference_model import InitialConditions, InputError, default_threads, simulate

from ._grid import Point, SweepGrid
from ._points import simulate_point
from ._store import Partition, encode_partition, write_partition

if TYPE_CHECKING:
    from distributed import Client

Finished = tuple[Partition, bytes | None]


def compute_point(grid: SweepGrid, point: Point, directory: str | None) -> Finished:
    """The task of one point: simulate it and encode its partition; write the file into
    ``directory`` (a path this worker sees) and return ``(record, None)``, or return
    ``(record, bytes)`` for the caller to write if ``directory`` is None."""
    frame = simulate_point(grid, point)
    data, record = encode_partition(frame, grid.fingerprint)
    if directory is None:
        return record, data
    write_partition(directory, point.point_id, data)
    return record, None


def run_serial(grid: SweepGrid, todo: list[Point]) -> Iterator[Finished]:
    """Simulate the points one after the other in this process, with all its cores."""
    if todo:
        warm_up(grid.scheme)
    for point in todo:
        frame = simulate_point(grid, point, n_threads=default_threads())
        data, record = encode_partition(frame, grid.fingerprint)
        yield record, data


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


def run_distributed(
    client: Client, grid: SweepGrid, todo: list[Point], target: str | None
) -> Iterator[Finished]:
    """Submit the points as tasks, at most a few per worker thread in flight, and yield each
    as it finishes. With a ``target`` directory the workers write the partitions there
    themselves; otherwise the bytes travel back for this process to write."""
    from distributed import as_completed

    threads = max(1, sum(client.nthreads().values()))
    token = uuid.uuid4().hex[:8]
    grid_future = client.scatter(grid, broadcast=True)
    pending = iter(todo)

    def submit(point: Point) -> Any:
        key = f"mqr-sweep-point-{point.point_id:06d}-{token}"
        return client.submit(compute_point, grid_future, point, target, key=key, pure=False)

    queue = as_completed([submit(p) for p in itertools.islice(pending, 2 * threads)])
    for future in queue:
        finished = future.result()
        future.release()
        nxt = next(pending, None)
        if nxt is not None:
            queue.add(submit(nxt))
        yield finished


def warm_up(scheme: str) -> None:
    """Load the compiled simulation kernels in this process (from Numba's on-disk cache) by
    simulating one roller for one label interval; later tasks then start at full speed."""
    from reference_model import SimulationSettings

    one = InitialConditions.from_arrays(
        frequency_hz=1.0, m0_Am2=[[1e-12, 0.0, 0.0]], v0_um_s=50.0, psi_deg=0.0
    )
    settings = SimulationSettings(scheme=scheme, duration_s=0.01)  # type: ignore[arg-type]
    simulate(one, settings=settings, n_threads=1)


def local_workers(asked: int | None, n_points: int) -> tuple[int, str]:
    """Worker processes to start for ``n_points`` points: the number asked (default: the
    cores), never more than the points nor the cores; and how that is said."""
    cores = default_threads()
    wanted = cores if asked is None else asked
    n = max(1, min(wanted, n_points, cores))
    text = f"local cluster, {n} worker{'s' if n != 1 else ''}"
    if asked is not None and n < asked:
        text += (
            f" ({asked} asked; at most one per point and per core, {cores} "
            f"core{'s' if cores != 1 else ''})"
        )
    return n, text


@contextmanager
def dask_client(
    client: Client | None,
    scheduler: str | None,
    workers: int | None,
    n_points: int,
    *,
    timeout_s: float = 20.0,
) -> Iterator[tuple[str, Client]]:
    """The Dask client to use, and a description of it; starts (and stops) a LocalCluster.

    Raises
    ------
    InputError
        The scheduler does not answer within ``timeout_s`` or its address is not one.
    """
    if client is not None:
        yield f"client of {client.scheduler_info().get('address', '?')}", client
        return
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            remote = Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, ValueError, TypeError) as exc:
            raise InputError(
                f"cannot connect to the Dask scheduler at {scheduler} within {timeout_s:g} s: "
                f"{exc}; check --scheduler (e.g. tcp://10.0.0.5:8786)"
            ) from None
        with remote:
            yield scheduler, remote
        return
    n, text = local_workers(workers, n_points)
    with _workers_ignore_ctrl_c():
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,  # heartbeat races at shutdown are not news
        )
    with cluster, Client(cluster) as local:
        yield text, local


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
