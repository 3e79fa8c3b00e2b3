"""The sweep directory on disk: how a run opens it, which points are finished, and what is
left when a run does not finish.

A sweep directory holds ``manifest.json``, ``ledger.jsonl``, ``points/point-NNNNNN.parquet``
and, once every point is there, ``summary.parquet`` and ``phase_diagram.png``. A partition is
written whole (:func:`~mqr_discover._io.replace_file`) and then recorded in the ledger with the
SHA-256 of its bytes; a point counts as finished only if its file matches that checksum, carries
the sweep's fingerprint and holds exactly the point's rows (its ``point_id``, frequency, field
and swept values, its roller ids). One run at a time works in a directory (a lock on it).

How a run opens ``out`` (:func:`open_sweep`):

- ``out`` does not exist: a new sweep is published at once (manifest, empty ledger) and its
  points are written into it as they finish.
- ``out`` holds this grid's sweep: it is resumed; partitions that fail their check are
  recomputed (a :class:`PartitionWarning` says which and why).
- ``force``: a new sweep is built aside and replaces ``out`` only once it is complete, and only
  if this tool wrote ``out``; until then ``out`` is untouched.

What is left when a run does not finish:

- bad input (:class:`~reference_model.InputError`, e.g. a point the simulator refuses): no
  trace of this run — a new sweep is removed, a resumed one keeps exactly the points it had;
- an interruption (Ctrl-C, SIGTERM, SIGKILL) or another failure (a lost scheduler, a full
  disk): every finished point is kept, and the same command resumes; a new sweep in which no
  point finished is removed;
- with ``force``: ``out`` as it was, nothing of this run.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import io
import json
import os
import shutil
import stat
import warnings
from collections.abc import Iterable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from reference_model import LABEL_NAMES, SCHEMA_VERSION

from .._io import (
    PACKAGE,
    InputError,
    append_line,
    atomic_directory,
    check_output,
    dumps_json,
    environment,
    input_file,
    own_files,
    package_version,
    read_json,
    remove_stale_staging,
    replace_file,
    utc_now,
)
from ._grid import FORMAT, Point, SweepGrid, grid_from_mapping
from ._points import POINT_COLUMN, point_coordinates

MANIFEST = "manifest.json"
LEDGER = "ledger.jsonl"
SUMMARY = "summary.parquet"
FIGURE = "phase_diagram.png"
POINTS = "points"
KIND = "mqr-discover sweep"
_FINGERPRINT_KEY = b"mqr_sweep_fingerprint"
#: A ledger line is well under this many bytes.
_LINE_BYTES = 512
#: Largest manifest read back: it holds every value of the grid (about 30 bytes each, so
#: 3 MB for the largest grid) and one record per run.
_MANIFEST_BYTES = 64 << 20


class PartitionWarning(UserWarning):
    """A partition of a resumed sweep failed its check (changed, damaged, swapped or missing)
    and is recomputed."""


def partition_name(point_id: int) -> str:
    """File name of a point's per-roller rows inside ``points/``."""
    return f"point-{point_id:06d}.parquet"


@dataclass(frozen=True)
class Partition:
    """A finished point: its file's checksum and its label counts.

    Attributes
    ----------
    point_id : int
    sha256 : str
        SHA-256 of the partition file's bytes (hex).
    rows : int
        Rollers in the partition.
    counts : dict of str to int
        Rollers of each label (``{"regular": .., "anomalous": .., "straight": ..}``).
    """

    point_id: int
    sha256: str
    rows: int
    counts: dict[str, int]

    def ledger_line(self) -> str:
        """The partition's line in ``ledger.jsonl``."""
        record = {
            "point_id": self.point_id,
            "file": f"{POINTS}/{partition_name(self.point_id)}",
            "rows": self.rows,
            "sha256": self.sha256,
        }
        return dumps_json(record, indent=None).rstrip("\n")


def label_counts(labels: Any) -> dict[str, int]:
    """Rollers of each label in a ``label`` column."""
    text = np.asarray(labels).astype(str)
    return {name: int(np.count_nonzero(text == name)) for name in LABEL_NAMES}


def encode_partition(frame: pd.DataFrame, fingerprint: str) -> tuple[bytes, Partition]:
    """The Parquet bytes of one point's rows, tagged with the sweep's fingerprint, and their
    :class:`Partition` record."""
    table = pa.Table.from_pandas(frame, preserve_index=False)
    metadata = dict(table.schema.metadata or {})
    metadata[_FINGERPRINT_KEY] = fingerprint.encode()
    buffer = io.BytesIO()
    pq.write_table(table.replace_schema_metadata(metadata), buffer)
    data = buffer.getvalue()
    point_id = int(frame[POINT_COLUMN].iloc[0]) if len(frame) else -1
    record = Partition(
        point_id=point_id,
        sha256=hashlib.sha256(data).hexdigest(),
        rows=len(frame),
        counts=label_counts(frame["label"]),
    )
    return data, record


def write_partition(directory: str | os.PathLike[str], point_id: int, data: bytes) -> Path:
    """Write a partition's bytes into ``directory`` (the sweep's ``points/``), durably."""
    return replace_file(Path(directory) / partition_name(point_id), data)


def table_bytes(frame: pd.DataFrame) -> bytes:
    """Parquet bytes of a table."""
    buffer = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), buffer)
    return buffer.getvalue()


def new_manifest(grid: SweepGrid) -> dict[str, Any]:
    """The manifest of a sweep that has just started."""
    return {
        "kind": KIND,
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "package": PACKAGE,
        "version": package_version(),
        "created_utc": utc_now(),
        "environment": environment(),
        "fingerprint": grid.fingerprint,
        "grid": grid.to_dict(),
        "n_points": grid.n_points,
        "rollers_per_point": grid.rollers_per_point,
        "n_rollers": grid.n_rollers,
        "status": "running",
        "runs": [],
    }


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The sweep manifest in ``out``, or ``None`` if ``out`` holds no readable sweep manifest."""
    try:
        payload = read_json(out / MANIFEST, what="sweep manifest", max_bytes=_MANIFEST_BYTES)
    except InputError:
        return None
    return payload if isinstance(payload, dict) and payload.get("kind") == KIND else None


@dataclass
class SweepDirectory:
    """The sweep directory of one run, and what the run has done in it.

    Attributes
    ----------
    out : Path
        The directory the user named.
    path : Path
        Where this run writes: ``out``, or (``mode == "replace"``) the staging directory that
        replaces ``out`` once the sweep is complete.
    mode : {"new", "resume", "replace"}
    manifest : dict
        The manifest, updated and written at the end of the run.
    finished : dict of int to Partition
        Finished points: verified at the start, or written by this run.
    rejected : list of (int, str)
        Points whose partition failed its check at the start, with the reason.
    written : list of int
        Points this run wrote.
    """

    out: Path
    path: Path
    mode: Literal["new", "resume", "replace"]
    manifest: dict[str, Any]
    finished: dict[int, Partition] = field(default_factory=dict)
    rejected: list[tuple[int, str]] = field(default_factory=list)
    written: list[int] = field(default_factory=list)

    @property
    def points_dir(self) -> Path:
        return self.path / POINTS

    def record(self, partition: Partition, data: bytes | None = None) -> None:
        """Note a finished point: write its bytes (unless a worker already wrote the file),
        then append its line to the ledger."""
        if data is not None:
            write_partition(self.points_dir, partition.point_id, data)
        self.written.append(partition.point_id)
        append_line(self.path / LEDGER, partition.ledger_line())
        self.finished[partition.point_id] = partition

    def write_file(self, name: str, data: bytes) -> Path:
        """Write one top-level file of the sweep (summary, figure), durably."""
        return replace_file(self.path / name, data)

    def write_manifest(self) -> None:
        replace_file(self.path / MANIFEST, dumps_json(self.manifest).encode())


def _lock(directory: Path, out: Path) -> int:
    """Hold an exclusive lock on ``directory`` (an open descriptor of it) so that one run at a
    time works in a sweep. File systems without locks (some network mounts) are used unlocked."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise InputError(
            f"another sweep is running in {out}; wait for it to finish or use another --out"
        ) from None
    except OSError as exc:  # pragma: no cover - no locks on this file system
        if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL, errno.EBADF):
            os.close(fd)
            raise
    return fd


def _initialise(path: Path, manifest: dict[str, Any]) -> None:
    (path / POINTS).mkdir()
    (path / LEDGER).touch()
    replace_file(path / MANIFEST, dumps_json(manifest).encode())


@contextmanager
def open_sweep(
    out: str | os.PathLike[str],
    grid: SweepGrid,
    *,
    force: bool = False,
    input_paths: Iterable[str | os.PathLike[str] | None] = (),
) -> Iterator[SweepDirectory]:
    """Open ``out`` for a run of ``grid``: create, resume or (``force``) replace it, as the
    module docstring says, and on leaving without success leave what it says.

    An exception that leaves the block gets a note (``exc.__notes__``) saying what was kept.

    Raises
    ------
    FileExistsError
        ``out`` exists and is not a sweep directory (without ``force``).
    InputError
        ``out`` holds another grid's sweep (without ``force``), is one of the inputs or holds
        one, cannot be written, or another run is working in it.
    """
    out = Path(out)
    inputs = [p for p in input_paths if p is not None]
    if os.path.lexists(out) and not force:
        opened = _resume(out, grid, inputs)
    elif os.path.lexists(out):
        opened = _replace(out, grid, inputs)
    else:
        opened = _create(out, grid, inputs)
    with opened as sweep:
        yield sweep


@contextmanager
def _create(out: Path, grid: SweepGrid, inputs: list[Any]) -> Iterator[SweepDirectory]:
    check_output(out, input_paths=inputs)
    manifest = new_manifest(grid)
    created = _missing_parents(out)
    with ExitStack() as stack:
        with atomic_directory(out, input_paths=inputs) as staging:
            _initialise(staging, manifest)
            lock = _lock(staging, out)  # the same directory once it is renamed to out
            stack.callback(os.close, lock)
        sweep = SweepDirectory(out=out, path=out, mode="new", manifest=manifest)
        try:
            yield sweep
        except BaseException as exc:
            # the ledger, not this run's memory, says what is kept: an exception can arrive
            # between a line reaching the file and the run noting it
            keep = bool(_recorded(sweep, grid)) and not isinstance(exc, InputError)
            if keep:
                exc.add_note(_kept(sweep, grid))
            else:
                _remove_own(out, lock, created)
                exc.add_note(f"no point was kept: {out} was removed")
            raise


def _missing_parents(out: Path) -> list[Path]:
    """The ancestors of ``out`` that do not exist yet, innermost first."""
    missing = []
    parent = Path(os.path.abspath(out)).parent
    while not os.path.lexists(parent) and parent != parent.parent:
        missing.append(parent)
        parent = parent.parent
    return missing


def _remove_own(out: Path, lock: int, created: list[Path]) -> None:
    """Remove the directory this run created, if ``out`` is still that directory, and the
    parents it created for it (if nothing else was put in them)."""
    try:
        same = os.path.samestat(os.fstat(lock), os.stat(out))
    except OSError:
        return
    if same:
        shutil.rmtree(out, ignore_errors=True)
    for parent in created:
        try:
            parent.rmdir()
        except OSError:
            break


def _recorded(sweep: SweepDirectory, grid: SweepGrid) -> set[int]:
    """The points the ledger records (the finished points, as the next run will find them)."""
    with own_files():
        return set(_ledger_entries(sweep.path / LEDGER, grid.n_points)[0])


def _kept(sweep: SweepDirectory, grid: SweepGrid) -> str:
    return (
        f"{len(_recorded(sweep, grid))} of {grid.n_points} points are finished and kept in "
        f"{sweep.out}; run the same command again to resume"
    )


@contextmanager
def _resume(out: Path, grid: SweepGrid, inputs: list[Any]) -> Iterator[SweepDirectory]:
    if out.is_symlink():
        raise FileExistsError(
            f"{out} is a symbolic link; give the sweep directory itself, or another --out"
        )
    if not out.is_dir():
        raise FileExistsError(f"{out} exists and is not a sweep directory; choose another --out")
    # Locked before the manifest is read: a --force run locks a sweep before it replaces it,
    # so what is read below stays the directory this run works in.
    lock = _lock(out, out)
    try:
        with own_files():
            manifest = read_manifest(out)
        if manifest is None:
            raise FileExistsError(
                f"{out} exists and is not a sweep directory (use --force to replace an output "
                "of mqr-discover, or choose another --out)"
            )
        if manifest.get("fingerprint") != grid.fingerprint:
            if manifest.get("format") != FORMAT:
                raise InputError(
                    f"{out} holds a sweep written by an earlier version of mqr-discover "
                    "(without partition checksums); use --force to run it again, or another --out"
                )
            raise InputError(
                f"{out} holds a sweep of a different grid (use --force to replace it, or "
                "another --out)"
            )
        check_output(out, force=True, input_paths=inputs)
        remove_stale_staging(out.parent)  # e.g. a --force run into out that was killed
        remove_stale_staging(out)
        remove_stale_staging(out / POINTS)
        sweep = SweepDirectory(out=out, path=out, mode="resume", manifest=manifest)
        before = {
            MANIFEST: _bytes_or_none(out / MANIFEST, _MANIFEST_BYTES),
            LEDGER: _bytes_or_none(out / LEDGER, _ledger_limit(grid.n_points)),
        }
        with own_files():
            _verify(sweep, grid)
        try:
            yield sweep
        except InputError:
            _undo(sweep, before)
            raise
        except BaseException as exc:
            exc.add_note(_kept(sweep, grid))
            raise
    finally:
        os.close(lock)


def _bytes_or_none(path: Path, max_bytes: int) -> bytes | None:
    """The bytes of one of the sweep's own files, or ``None`` if it is missing, not a regular
    file or larger than ``max_bytes`` (then it is not restored by :func:`_undo`)."""
    try:
        info = path.lstat()
        if not stat.S_ISREG(info.st_mode) or info.st_size > max_bytes:
            return None
        return path.read_bytes()
    except OSError:
        return None


def _undo(sweep: SweepDirectory, before: dict[str, bytes | None]) -> None:
    """Take back what a resumed run changed: its partitions, and the ledger and manifest as
    they were when it began (``before``: their bytes, ``None`` for a missing file)."""
    for point_id in sweep.written:
        (sweep.points_dir / partition_name(point_id)).unlink(missing_ok=True)
    for name, data in before.items():
        path = sweep.path / name
        now = path.read_bytes() if path.is_file() else None
        if data is not None and now != data:
            replace_file(path, data)


@contextmanager
def _replace(out: Path, grid: SweepGrid, inputs: list[Any]) -> Iterator[SweepDirectory]:
    check_output(out, force=True, input_paths=inputs)
    with ExitStack() as stack:
        if out.is_dir() and not out.is_symlink():
            stack.callback(os.close, _lock(out, out))  # no run resumes it meanwhile
        staging = stack.enter_context(atomic_directory(out, force=True, input_paths=inputs))
        manifest = new_manifest(grid)
        _initialise(staging, manifest)
        sweep = SweepDirectory(out=out, path=staging, mode="replace", manifest=manifest)
        try:
            yield sweep
        except BaseException as exc:
            exc.add_note(f"{out} is left as it was; nothing of this run is kept")
            raise


def _ledger_limit(n_points: int) -> int:
    """Largest ledger a sweep of ``n_points`` writes: a line per point, another per point
    recomputed in one run, and room to spare [bytes]."""
    return 2 * _LINE_BYTES * n_points + (1 << 20)


def _ledger_entries(path: Path, n_points: int) -> tuple[dict[int, dict[str, Any]], str]:
    """The last well-formed record of each point in a ledger, and what was wrong with the rest
    (``""`` if nothing). A final line without its newline was torn by a crash: it is dropped
    without comment."""
    limit = _ledger_limit(n_points)
    if not os.path.lexists(path):
        return {}, ""
    try:
        input_file(path, what="sweep ledger", max_bytes=limit)
        data = path.read_bytes()
    except (InputError, OSError) as exc:
        return {}, f"{LEDGER} ignored ({exc})"
    lines = data.split(b"\n")
    entries: dict[int, dict[str, Any]] = {}
    bad = 0
    for line in lines[:-1]:  # lines[-1] is empty, or a torn last line
        try:
            record = json.loads(line)
            point_id, sha, rows = record["point_id"], record["sha256"], record["rows"]
            ok = (
                type(point_id) is int
                and 0 <= point_id < n_points
                and type(rows) is int
                and isinstance(sha, str)
                and len(sha) == 64
            )
        except (ValueError, TypeError, KeyError):
            ok = False
        if ok:
            entries[point_id] = record
        else:
            bad += 1
    return entries, (f"{bad} unreadable line(s) of {LEDGER} ignored" if bad else "")


def _check_partition(
    path: Path, grid: SweepGrid, point: Point, sha256: str, *, whole: bool = False
) -> tuple[Partition | None, pd.DataFrame | None, str]:
    """Check one partition file against its ledger checksum and the point it must hold.

    Returns the partition (``None`` if it fails, with the reason) and, with ``whole``, its rows.
    """
    try:
        input_file(path, what="partition", max_bytes=(1 << 20) + 1024 * grid.rollers_per_point)
        data = path.read_bytes()
    except (InputError, OSError) as exc:
        return None, None, f"its file cannot be used ({exc})"
    if hashlib.sha256(data).hexdigest() != sha256:
        return None, None, "its bytes do not match the checksum in the ledger (changed or damaged)"
    try:
        table = pq.read_table(pa.BufferReader(data))
        frame = table.to_pandas()
    except (pa.ArrowException, OSError, ValueError) as exc:
        return None, None, f"it is not a readable Parquet file ({exc})"
    tag = (table.schema.metadata or {}).get(_FINGERPRINT_KEY, b"")
    if tag != grid.fingerprint.encode():
        return None, None, "it belongs to another grid (its fingerprint differs)"
    if len(frame) != grid.rollers_per_point:
        return None, None, f"it has {len(frame)} rows, not {grid.rollers_per_point}"
    for column, value in point_coordinates(grid, point).items():
        if column not in frame or not bool((frame[column].to_numpy() == value).all()):
            return None, None, f"its rows are not those of {point.describe()} ({column} differs)"
    first = point.block * grid.rollers_per_point
    expected = np.arange(first, first + grid.rollers_per_point, dtype=np.int64)
    if "roller_id" not in frame or not np.array_equal(frame["roller_id"].to_numpy(), expected):
        return None, None, f"its roller ids are not those of {point.describe()}"
    if "label" not in frame:
        return None, None, "it has no label column"
    partition = Partition(point.point_id, sha256, len(frame), label_counts(frame["label"]))
    return partition, (frame if whole else None), ""


def _verify(sweep: SweepDirectory, grid: SweepGrid) -> None:
    """Find the finished points of a resumed sweep; warn about partitions that fail their
    check (they are recomputed), and rewrite the ledger with only the finished points."""
    entries, problem = _ledger_entries(sweep.path / LEDGER, grid.n_points)
    points = grid.points()
    for point_id, entry in sorted(entries.items()):
        path = sweep.points_dir / partition_name(point_id)
        partition, _, reason = _check_partition(path, grid, points[point_id], entry["sha256"])
        if partition is None:
            sweep.rejected.append((point_id, reason))
        else:
            sweep.finished[point_id] = partition
    unrecorded = grid.n_points - len(entries)
    if sweep.manifest.get("status") == "complete" and unrecorded:
        # a crash leaves a few points unrecorded, never in a sweep that finished
        problem = "; ".join(
            filter(None, [problem, f"{unrecorded} point(s) missing from {LEDGER} are recomputed"])
        )
    if sweep.rejected or problem:
        shown = "; ".join(f"point {pid}: {why}" for pid, why in sweep.rejected[:3])
        more = f" (and {len(sweep.rejected) - 3} more)" if len(sweep.rejected) > 3 else ""
        warnings.warn(
            f"{sweep.out}: {len(sweep.rejected)} finished partition(s) failed their check and "
            f"are recomputed{': ' if shown else ''}{shown}{more}"
            f"{'; ' if problem else ''}{problem}",
            PartitionWarning,
            stacklevel=4,
        )
    text = "".join(p.ledger_line() + "\n" for _, p in sorted(sweep.finished.items())).encode()
    path = sweep.path / LEDGER
    if not path.is_file() or path.read_bytes() != text:  # torn, stale or repeated lines
        replace_file(path, text)


def read_sweep_rollers(out: str | os.PathLike[str]) -> pd.DataFrame:
    """Per-roller rows of a finished sweep, in ``point_id`` order.

    Every partition is checked as a resumed sweep checks it (its checksum in the ledger, the
    grid's fingerprint, the point's rows) before it is returned.

    Raises
    ------
    InputError
        ``out`` is not a finished sweep, or a partition fails its check (rerunning the same
        sweep command recomputes it).
    """
    out = Path(out)
    manifest = read_manifest(out)
    if manifest is None:
        raise InputError(f"{out} is not a sweep directory (no readable {MANIFEST})")
    if manifest.get("format") != FORMAT:
        raise InputError(
            f"{out} was written by an earlier version of mqr-discover sweep (without partition "
            "checksums); run the sweep again with --force"
        )
    if manifest.get("status") != "complete" or not (out / SUMMARY).is_file():
        raise InputError(f"{out} is not a finished sweep (no {SUMMARY}; rerun the sweep)")
    try:
        grid = grid_from_mapping(manifest.get("grid"))  # type: ignore[arg-type]
    except InputError as exc:
        raise InputError(f"{out / MANIFEST}: grid: {exc}") from None
    if grid.fingerprint != manifest.get("fingerprint"):
        raise InputError(f"{out / MANIFEST}: the grid does not match its fingerprint")
    entries, _ = _ledger_entries(out / LEDGER, grid.n_points)
    frames = []
    for point in grid.points():
        path = out / POINTS / partition_name(point.point_id)
        entry = entries.get(point.point_id)
        if entry is None:
            raise InputError(
                f"{path} is not recorded in {out / LEDGER}; rerun the same sweep command"
            )
        _, frame, reason = _check_partition(path, grid, point, entry["sha256"], whole=True)
        if frame is None:
            raise InputError(f"{path}: {reason}; rerun the same sweep command to recompute it")
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)
