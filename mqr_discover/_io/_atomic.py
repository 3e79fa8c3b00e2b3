"""Writing outputs safely: all or nothing, never over what this tool did not write.

Every output directory is built in a hidden staging sibling
``.NAME.HOST-PID-TOKEN.partial`` and renamed into place only when complete. The rename never
replaces an output that appeared meanwhile (``renameat2(RENAME_NOREPLACE)`` on Linux), so of two
runs to the same path only one succeeds. ``force=True`` replaces only a directory that carries the
marker file :data:`MARKER` (written into every output directory), an empty directory, or a
dataset of an earlier version (its ``manifest.json`` names this package), and never one of the
command's own inputs: those passed as ``input_paths`` and every file read through
:func:`~mqr_discover._io.input_file` while :func:`reading_inputs` is active (the command line
keeps it active for the whole command). Before the rename every file written and the staging
directory are flushed to disk (``fsync``), so that a crash never publishes a half-written output,
and the parent directory is flushed after it. Staging directories of runs that were killed
(their process no longer exists) are removed by the next run that writes beside them. Outputs
get the usual permissions (``0o777`` / ``0o666`` less the umask, which the system applies).
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import re
import secrets
import shutil
import socket
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reference_model import InputError

from ._json import read_json
from ._registry import inputs_read, own_files

if TYPE_CHECKING:
    import pandas as pd

#: File in every output directory: ``force=True`` replaces only directories that have it.
MARKER = ".mqr-discover"
_MARKER_TEXT = "written by mqr-discover; --force may replace this directory\n"
#: Staging and old-copy entries: ``.PREFIX.HOST-PID-TOKEN.partial`` / ``....old``, HOST a hash
#: of the host name (a process id means nothing on another machine sharing the directory).
_STAGING = re.compile(r"^\..*\.([0-9a-f]{6})-(\d+)-[0-9a-f]{8}\.(partial|old)$")
_HOST = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:6]
_PREFIX_CHARS = 40
_NAME_MAX = 255
#: Longest path the system opens (Linux PATH_MAX, with its terminating NUL).
_PATH_MAX = 4096
#: Room for the staging name beside the output and the files written into it.
_STAGING_EXTRA = 128

_RENAME_NOREPLACE = 1
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2: Any
try:
    _renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    _renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p]
    _renameat2.argtypes.append(ctypes.c_uint)
    _renameat2.restype = ctypes.c_int
except (AttributeError, OSError):  # pragma: no cover - not glibc >= 2.28
    _renameat2 = None

PathLike = str | os.PathLike[str]


def _all_inputs(given: Iterable[PathLike | None]) -> list[tuple[str, Path]]:
    listed = [(str(p), Path(os.path.realpath(p))) for p in given if p is not None]
    return listed + [(str(p), p) for p in sorted(inputs_read())]


def _check_inputs(shown: Path, out: Path, given: Iterable[PathLike | None]) -> None:
    """``out`` must not be an input nor contain one (after resolving links)."""
    real = Path(os.path.realpath(out))
    for name, source in _all_inputs(given):
        if source == real or real in source.parents:
            raise InputError(f"the output {shown} would replace this command's input {name}")


def check_output(
    out: PathLike,
    *,
    force: bool = False,
    input_paths: Iterable[PathLike | None] = (),
    directory: bool = True,
) -> Path:
    """Check, before any work, that ``out`` can be written; return its absolute path.

    Parameters
    ----------
    out : path
        Output directory (``directory=True``) or file.
    force : bool
        Whether an existing output may be replaced (only one this tool wrote, see the module
        docstring; for a file, an existing regular file).
    input_paths : iterable of path
        The command's inputs: ``out`` must not be one of them nor contain one.
    directory : bool
        ``out`` is a directory (else a file).

    Raises
    ------
    FileExistsError
        ``out`` exists and ``force`` is false.
    InputError
        ``out`` is an input, is not something ``force`` may replace, has a name the file
        system cannot hold, or its parent cannot be written.
    """
    shown = Path(out)
    try:
        os.fspath(shown).encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(
            f"the output path {os.fsencode(shown)!r} is not valid UTF-8 (outputs record their "
            "path as text): choose a UTF-8 name"
        ) from None
    out = Path(os.path.abspath(out))
    cwd = Path(os.getcwd())
    if shown.name in ("", ".", "..") or out == cwd or out in cwd.parents:
        raise InputError(f"cannot write the output to {shown}: give the name of a new directory")
    if len(os.fsencode(out.name)) > _NAME_MAX:
        raise InputError(
            f"output name {out.name[:20]}... is {len(os.fsencode(out.name))} bytes long; "
            f"file names can have at most {_NAME_MAX}"
        )
    longest = max((len(os.fsencode(part)) for part in out.parts), default=0)
    if len(os.fsencode(out)) + _STAGING_EXTRA >= _PATH_MAX or longest > _NAME_MAX:
        raise InputError(
            f"the output path {str(shown)[:40]}... is too long ({len(os.fsencode(out))} bytes, "
            f"a directory name of {longest}); paths can have at most "
            f"{_PATH_MAX - _STAGING_EXTRA - 1} bytes and names {_NAME_MAX}"
        )
    _check_inputs(shown, out, input_paths)
    if os.path.lexists(out):
        if not force:
            raise FileExistsError(f"{shown} already exists (use --force to replace it)")
        _check_replaceable(shown, directory)
    _check_writable(out.parent)
    return out


def _check_replaceable(out: Path, directory: bool) -> None:
    if not directory:
        if out.is_symlink() or not out.is_file():
            raise InputError(f"{out} exists and is not a regular file; refusing to replace it")
        return
    if out.is_symlink() or not out.is_dir():
        raise InputError(f"{out} exists and is not a directory; refusing to replace it")
    if not written_here(out):
        raise InputError(
            f"{out} was not written by mqr-discover (no {MARKER} marker); refusing to replace "
            "it with --force: remove it yourself or choose another --out"
        )


#: What earlier versions (before the marker) wrote into a dataset or a sweep directory.
_EARLIER_FILES = frozenset(
    {
        "manifest.json",
        "rollers.parquet",
        "trajectories.parquet",
        "trajectories.png",
        "summary.parquet",
        "phase_diagram.png",
        "ledger.jsonl",
        "points",
    }
)
_EARLIER_POINT = re.compile(r"^point-\d+\.parquet$")


def _only_earlier_files(directory: Path) -> bool:
    """Every entry of ``directory`` is one an earlier version wrote (so nothing else is lost)."""
    for entry in directory.iterdir():
        if entry.name not in _EARLIER_FILES:
            return False
        if entry.name == "points":
            if entry.is_symlink() or not entry.is_dir():
                return False
            if not all(_EARLIER_POINT.match(p.name) for p in entry.iterdir()):
                return False
        elif entry.is_symlink() or not entry.is_file():
            return False
    return True


def written_here(directory: PathLike) -> bool:
    """Whether ``force=True`` may replace ``directory``: it has the :data:`MARKER` file, is
    empty, or is a dataset or sweep of an earlier version: its ``manifest.json`` names this
    package and it holds only the files those versions wrote (a manifest copied into a
    directory of one's own does not make it replaceable)."""
    directory = Path(directory)
    if (directory / MARKER).is_file() or not any(directory.iterdir()):
        return True
    if not _only_earlier_files(directory):
        return False
    try:
        with own_files():  # read to tell what wrote it, not an input of the command
            manifest = read_json(directory / "manifest.json", what="manifest")
    except InputError:
        return False
    return isinstance(manifest, dict) and manifest.get("package") == "mqr-discover"


def _check_writable(parent: Path) -> None:
    """Probe the nearest existing ancestor of ``parent`` by creating and removing a directory."""
    ancestor = parent
    while not os.path.lexists(ancestor) and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"cannot write under {ancestor}: it is not a directory")
    probe = ancestor / f".mqr-probe.{os.getpid()}-{secrets.token_hex(4)}"
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise InputError(f"cannot write in {ancestor}: {exc.strerror}") from exc


def _staging_path(out: Path, kind: str) -> Path:
    prefix = out.name[:_PREFIX_CHARS]
    return out.with_name(f".{prefix}.{_HOST}-{os.getpid()}-{secrets.token_hex(4)}.{kind}")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_staging(parent: PathLike) -> list[Path]:
    """Remove staging directories (and old copies) in ``parent`` left by killed runs.

    Only entries named like this tool's staging entries, made on this host by a process that
    no longer exists, are removed: directories that hold its :data:`MARKER`, and staging files
    of single-file outputs. Returns what was removed.
    """
    removed = []
    with suppress(OSError):
        for entry in os.scandir(parent):
            match = _STAGING.match(entry.name)
            if match is None or match.group(1) != _HOST or _alive(int(match.group(2))):
                continue
            path = Path(entry.path)
            if entry.is_dir(follow_symlinks=False) and (path / MARKER).is_file():
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
            elif entry.is_file(follow_symlinks=False) and match.group(3) == "partial":
                path.unlink(missing_ok=True)  # a single-file output being written
                removed.append(path)
    return removed


def _make_parents(parent: Path) -> list[Path]:
    """Create the missing ancestors of an output; return them, outermost first. If one
    cannot be made, those made before it are removed again."""
    missing = []
    while not os.path.lexists(parent):
        missing.append(parent)
        parent = parent.parent
    created: list[Path] = []
    try:
        for path in reversed(missing):
            path.mkdir()
            created.append(path)
    except BaseException:
        _remove_dirs(created)
        raise
    return created


def _remove_dirs(created: list[Path]) -> None:
    for path in reversed(created):
        with suppress(OSError):
            path.rmdir()


def _rename(src: Path, dst: Path, flags: int) -> bool:
    """``renameat2(src, dst, flags)``; False when the system or file system lacks it."""
    if _renameat2 is None:  # pragma: no cover
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), flags) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    if code == errno.EEXIST or code == errno.ENOTEMPTY:
        raise FileExistsError(
            f"{dst} was created by another run while this one was working; it is kept and "
            "this run's output is discarded"
        )
    raise OSError(code, os.strerror(code), str(dst))


def _publish(staging: Path, out: Path, *, force: bool, directory: bool) -> None:
    """Move ``staging`` to ``out``: never over an output that appeared meanwhile; with
    ``force``, swap atomically with the existing one (checked again) and discard it."""
    if force and os.path.lexists(out):
        _check_replaceable(out, directory)
        try:
            swapped = _rename(staging, out, _RENAME_EXCHANGE)
        except FileNotFoundError:  # pragma: no cover - removed meanwhile
            swapped = False
        if swapped:
            _discard(staging)
            return
        if os.path.lexists(out):  # pragma: no cover - no renameat2
            old = _staging_path(out, "old")
            os.rename(out, old)
            os.rename(staging, out)
            _discard(old)
            return
    if _rename(staging, out, _RENAME_NOREPLACE):
        return
    if os.path.lexists(out):  # pragma: no cover - no renameat2: checked, not atomic
        raise FileExistsError(f"{out} was created by another run while this one was working")
    os.rename(staging, out)  # pragma: no cover


def _sync_tree(root: Path) -> None:
    """Flush every regular file below ``root`` and every directory of it to disk."""
    for directory, _, files in os.walk(root):
        for name in files:
            _fsync(Path(directory) / name, os.O_RDONLY)
        _fsync(Path(directory), os.O_RDONLY | os.O_DIRECTORY)


def _fsync(path: Path, flags: int) -> None:
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _discard(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def with_path(exc: OSError, path: PathLike) -> OSError:
    """``exc`` with ``path`` as its file name when it names none (a write that fails for a
    full disk, ENOSPC, or a file size limit, EFBIG, names no file): the error then says where.

    The message keeps the ``[Errno N]`` and the reason, without the details a library appends
    (pyarrow's "Error writing bytes to file. Detail: ...").
    """
    code = exc.errno
    if exc.filename is not None or code is None:  # named, or a message of this package's own
        return exc
    out = OSError(code, os.strerror(code), os.fspath(path))
    out.__cause__ = exc
    return out


@contextmanager
def atomic_directory(
    out: PathLike, *, force: bool = False, input_paths: Iterable[PathLike | None] = ()
) -> Iterator[Path]:
    """Build a directory in a temporary sibling and move it to ``out`` only on success.

    Parameters
    ----------
    out : path
        Final directory.
    force : bool
        Replace an existing ``out`` that this tool wrote (see :func:`check_output`); otherwise
        an existing ``out`` raises ``FileExistsError``.
    input_paths : iterable of path
        The command's inputs, which ``out`` must not replace.

    Yields
    ------
    Path
        The staging directory to write into (it already holds :data:`MARKER`). On an
        exception (also ``KeyboardInterrupt`` and ``SystemExit``) it is removed and ``out`` is
        left as it was.

    Raises
    ------
    FileExistsError
        ``out`` exists without ``force``, or another run created it meanwhile.
    InputError
        As :func:`check_output`.
    """
    input_paths = list(input_paths)
    out = check_output(out, force=force, input_paths=input_paths)
    created = _make_parents(out.parent)
    remove_stale_staging(out.parent)
    staging = _staging_path(out, "partial")
    try:
        staging.mkdir(0o777)  # the umask applies
        (staging / MARKER).write_text(_MARKER_TEXT)
        yield staging
        _check_inputs(out, out, input_paths)  # inputs read while the output was built
        _publish(staging, out, force=force, directory=True)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_dirs(created)
        raise with_path(exc, out) from exc
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_dirs(created)
        raise


@contextmanager
def atomic_file(
    out: PathLike, *, force: bool = False, input_paths: Iterable[PathLike | None] = ()
) -> Iterator[Path]:
    """Write a single file through a temporary sibling, moved to ``out`` only on success.

    As :func:`atomic_directory`, for one file: yields the staging path to write to (created
    empty, mode ``0o666`` less the umask). ``force`` replaces an existing regular file.
    """
    input_paths = list(input_paths)
    out = check_output(out, force=force, input_paths=input_paths, directory=False)
    created = _make_parents(out.parent)
    remove_stale_staging(out.parent)
    staging = _staging_path(out, "partial")
    try:
        os.close(os.open(staging, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # less the umask
        yield staging
        _check_inputs(out, out, input_paths)
        _fsync(staging, os.O_RDONLY)
        if force and os.path.lexists(out):
            _check_replaceable(out, directory=False)
            os.replace(staging, out)
        elif not _rename(staging, out, _RENAME_NOREPLACE):  # pragma: no cover
            os.rename(staging, out)
        with suppress(OSError):
            _fsync(out.parent, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        staging.unlink(missing_ok=True)
        _remove_dirs(created)
        raise with_path(exc, out) from exc
    except BaseException:
        staging.unlink(missing_ok=True)
        _remove_dirs(created)
        raise


def write_csv(
    table: pd.DataFrame,
    out: PathLike,
    *,
    force: bool = False,
    input_paths: Iterable[PathLike | None] = (),
) -> Path:
    """Write ``table`` to the CSV file ``out`` atomically (:func:`atomic_file`)."""
    with atomic_file(out, force=force, input_paths=input_paths) as staging:
        table.to_csv(staging, index=False)
    return Path(out)
