"""Durable single files inside an output directory that already exists.

Most outputs are built in a staging directory and published whole
(:func:`~mqr_discover._io.atomic_directory`). An output that grows while a command runs — a
sweep's per-point partitions and its ledger — is written into its directory one file at a time
instead, so that a run that is killed keeps what it finished. Each such file must then be whole
or absent, also after a crash or a power cut: :func:`replace_file` writes a hidden staging
sibling (named as :func:`~mqr_discover._io.remove_stale_staging` recognises, so that the next
run removes it if the writer died), flushes it to disk, renames it over the target and flushes
the directory entry. :func:`append_line` adds one line to a log, flushed to disk; a crash can
tear only the last line, which has no newline then and is ignored by its reader.
"""

from __future__ import annotations

import os
from pathlib import Path

# The staging name of the atomic writer, so that stale files are recognised by the same rule.
from ._atomic import _staging_path, with_path


def _sync_directory(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def replace_file(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` (in an existing directory) whole or not at all, durably.

    ``path`` holds its earlier content or ``data``, never a part of it, whatever happens to the
    process or the machine. Mode ``0o666`` less the umask.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    staging = _staging_path(path, "partial")
    try:
        fd = os.open(staging, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(staging, path)
    except OSError as exc:
        staging.unlink(missing_ok=True)
        raise with_path(exc, path) from exc
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    _sync_directory(path.parent)
    return path


def append_line(path: str | os.PathLike[str], line: str) -> None:
    """Append ``line`` and a newline to the text file ``path`` (created if missing), durably.

    The line goes in one ``write`` to a file opened for appending, so lines of one writer never
    interleave; ``line`` must not contain a newline.
    """
    if "\n" in line:
        raise ValueError("append_line writes one line: the text holds a newline")
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        data = (line + "\n").encode("utf-8")
        if os.write(fd, data) != len(data):  # pragma: no cover - a full disk mid-line
            raise OSError(f"short write to {path}")
        os.fsync(fd)
    except OSError as exc:
        raise with_path(exc, path) from exc
    finally:
        os.close(fd)
