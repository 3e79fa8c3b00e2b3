"""The sweep directory on disk: atomic file writes, the manifest, and which points are done."""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from reference_model import SCHEMA_VERSION

from .._io import environment, package_version
from ._grid import SweepGrid
from ._summary import partition_name

MANIFEST = "manifest.json"
SUMMARY = "summary.parquet"
FIGURE = "phase_diagram.png"
POINTS = "points"
_KIND = "mqr-discover sweep"
_FINGERPRINT_KEY = b"mqr_sweep_fingerprint"


def now_utc() -> str:
    """The current time, ISO 8601 in UTC, to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def write_atomic(path: Path, write: Any) -> None:
    """Write ``path`` so that it exists whole or not at all.

    ``write(file)`` fills a temporary file in the same directory (its name starts with a dot,
    so dataset readers skip it); the file is flushed to disk and renamed over ``path``, and the
    directory entry is synced too.
    """
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write a JSON file atomically."""
    text = (json.dumps(payload, indent=2) + "\n").encode()
    write_atomic(path, lambda handle: handle.write(text))


def write_parquet(path: Path, frame: pd.DataFrame, fingerprint: str | None = None) -> None:
    """Write a table atomically, tagged with the sweep's fingerprint if given."""
    table = pa.Table.from_pandas(frame, preserve_index=False)
    if fingerprint is not None:
        metadata = dict(table.schema.metadata or {})
        metadata[_FINGERPRINT_KEY] = fingerprint.encode()
        table = table.replace_schema_metadata(metadata)
    write_atomic(path, lambda handle: pq.write_table(table, handle))


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The sweep manifest in ``out``, or ``None`` if ``out`` is not a sweep directory."""
    try:
        payload = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return payload if isinstance(payload, dict) and payload.get("kind") == _KIND else None


def prepare(out: Path, grid: SweepGrid, *, force: bool) -> dict[str, Any]:
    """Create the sweep directory, or check that an existing one holds this very sweep.

    Returns the manifest to continue (a new one for a new directory).

    Raises
    ------
    FileExistsError
        ``out`` exists and is not a sweep directory.
    ValueError
        ``out`` holds a sweep of a different grid and ``force`` is not set.
    """
    manifest = read_manifest(out) if out.exists() else None
    if out.exists() and manifest is None and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out} exists and is not a sweep directory")
    if manifest is not None and manifest.get("fingerprint") != grid.fingerprint and not force:
        raise ValueError(
            f"{out} holds a sweep of a different grid (use --force to replace it, or another --out)"
        )
    if manifest is not None and force:
        shutil.rmtree(out)
        manifest = None
    (out / POINTS).mkdir(parents=True, exist_ok=True)
    if manifest is None:
        manifest = {
            "kind": _KIND,
            "schema_version": SCHEMA_VERSION,
            "package": "mqr-discover",
            "version": package_version(),
            "created_utc": now_utc(),
            "environment": environment(),
            "fingerprint": grid.fingerprint,
            "grid": grid.to_dict(),
            "n_points": grid.n_points,
            "rollers_per_point": grid.rollers_per_point,
            "n_rollers": grid.n_rollers,
            "status": "running",
            "runs": [],
        }
        write_json(out / MANIFEST, manifest)
    return manifest


def finished_points(out: Path, grid: SweepGrid) -> set[int]:
    """Point ids whose partition is complete; removes temporary files left by a crash.

    A partition counts only if it was renamed into place (writes are atomic), carries this
    sweep's fingerprint and holds ``rollers_per_point`` rows.
    """
    directory = out / POINTS
    for stale in directory.glob(".*.tmp"):
        stale.unlink(missing_ok=True)
    done = set()
    for point in grid.points():
        path = directory / partition_name(point.point_id)
        if not path.exists():
            continue
        try:
            meta = pq.read_metadata(path)
        except (OSError, pa.ArrowException):
            continue
        tag = (meta.metadata or {}).get(_FINGERPRINT_KEY, b"").decode()
        if tag == grid.fingerprint and meta.num_rows == grid.rollers_per_point:
            done.add(point.point_id)
    return done


def read_labels(out: Path, point_id: int) -> pd.DataFrame:
    """The ``label`` column of one partition."""
    return pd.read_parquet(out / POINTS / partition_name(point_id), columns=["label"])


def read_sweep_rollers(out: str | os.PathLike[str]) -> pd.DataFrame:
    """Per-roller rows of a finished sweep, in ``point_id`` order.

    Only the partitions that the sweep's ``summary.parquet`` lists are read, so an unfinished
    sweep (no summary yet) raises rather than returning part of the points.

    Raises
    ------
    ValueError
        ``out`` is not a finished sweep directory.
    """
    out = Path(out)
    if read_manifest(out) is None or not (out / SUMMARY).exists():
        raise ValueError(f"{out} is not a finished sweep (no {SUMMARY}; rerun the sweep)")
    files = pd.read_parquet(out / SUMMARY, columns=["file"])["file"]
    return pd.concat([pd.read_parquet(out / f) for f in files], ignore_index=True)
