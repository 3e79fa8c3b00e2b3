"""Input files: every file a command reads is checked here before it is opened.

An input must be an existing regular file (a FIFO would block, ``/dev/zero`` never ends) of a
bounded size; tables must be CSV or Parquet. Each check fails with one
:class:`~reference_model.InputError` line that names the file.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from reference_model import InputError

from ._registry import register_input

if TYPE_CHECKING:
    import pandas as pd

#: Largest parameter file, grid, manifest or other JSON/TOML input [bytes].
MAX_CONFIG_BYTES = 1 << 20
#: Largest table input (CSV or Parquet) [bytes]: a table in memory takes several times its
#: file size, so this keeps one input well inside the memory of a workstation.
MAX_TABLE_BYTES = 2 << 30


def input_file(
    path: str | os.PathLike[str], *, what: str = "file", max_bytes: int | None = None
) -> Path:
    """Check that ``path`` is a regular file (symbolic links followed) of at most ``max_bytes``.

    Parameters
    ----------
    path : path
        The input.
    what : str
        What the file is, for messages (``"parameter file"``, ``"tracks table"``).
    max_bytes : int, optional
        Largest accepted size [bytes].

    Returns
    -------
    Path

    Raises
    ------
    InputError
        ``path`` is missing, a directory, a FIFO, a socket or a device, or too large.
    """
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be read: {exc.strerror}") from exc
    if stat.S_ISDIR(info.st_mode):
        raise InputError(f"{what} {path} is a directory; give a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(
            f"{what} {path} is not a regular file (a FIFO, socket or device); give a file"
        )
    if max_bytes is not None and info.st_size > max_bytes:
        raise InputError(
            f"{what} {path} is {info.st_size:,} bytes; at most {max_bytes:,} are accepted"
        )
    register_input(path)
    return path


def file_digest(path: str | os.PathLike[str]) -> dict[str, int | str]:
    """Size [bytes] and SHA-256 of a file, as an output's manifest records them."""
    import hashlib

    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as handle:
        while chunk := handle.read(1 << 20):
            digest.update(chunk)
            size += len(chunk)
    return {"bytes": size, "sha256": digest.hexdigest()}


def record_files(directory: str | os.PathLike[str], names: Sequence[str]) -> dict[str, Any]:
    """The size and SHA-256 of each of ``names`` present in ``directory``, for its manifest's
    ``files`` (:func:`verify_files` checks them when the directory is read)."""
    base = Path(directory)
    return {name: file_digest(base / name) for name in names if (base / name).is_file()}


def verify_files(
    directory: str | os.PathLike[str], raw: Any, names: Sequence[str], *, what: str
) -> None:
    """The tables of an output directory are those its manifest records (size and SHA-256).

    A manifest that records none (``files`` absent: older versions, other tools) is not
    checked; one that does must record exactly the tables of ``names`` that are there.

    Parameters
    ----------
    directory : path
        The directory (a dataset, a tracks output).
    raw : object
        Its manifest as read (a dict).
    names : sequence of str
        The table files it may hold.
    what : str
        What the directory is, for messages (``"dataset"``).

    Raises
    ------
    InputError
        A recorded file is missing, of another size or content, or a table is there that the
        manifest does not record.
    """
    directory = Path(directory)
    where = directory / "manifest.json"
    if not isinstance(raw, dict) or "files" not in raw:
        return
    files = raw["files"]
    if not isinstance(files, dict) or not set(files) <= set(names):
        raise InputError(f"{where}: 'files' must map {' and/or '.join(names)} to their digests")
    for name in names:
        path = directory / name
        if name not in files:
            if path.exists():
                raise InputError(
                    f"{path} is not recorded in {where}: it was added after the {what} was written"
                )
            continue
        entry = files[name]
        if not (
            isinstance(entry, dict)
            and isinstance(entry.get("bytes"), int)
            and isinstance(entry.get("sha256"), str)
        ):
            raise InputError(f"{where}: files.{name} must give its bytes and sha256")
        if not path.exists():
            raise InputError(f"{directory} is not a {what}: no {name}")
        input_file(path, what=f"{what} file", max_bytes=MAX_TABLE_BYTES)
        actual = file_digest(path)
        if actual != {"bytes": entry["bytes"], "sha256": entry["sha256"]}:
            raise InputError(
                f"{path} is not the file its manifest records ({actual['bytes']:,} bytes, "
                f"sha256 {str(actual['sha256'])[:12]}..., recorded {entry['bytes']:,} bytes, "
                f"{str(entry['sha256'])[:12]}...): it was changed or damaged after it was written (a "
                "table of your own: remove 'files' from the manifest)"
            )


def read_text(
    path: str | os.PathLike[str], *, what: str = "file", max_bytes: int = MAX_CONFIG_BYTES
) -> str:
    """The UTF-8 text of a regular input file of at most ``max_bytes`` (see :func:`input_file`)."""
    path = input_file(path, what=what, max_bytes=max_bytes)
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)  # the size can change after the check
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be read: {exc.strerror}") from exc
    if len(data) > max_bytes:
        raise InputError(f"{what} {path} is larger than {max_bytes:,} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {path} is not UTF-8 text (byte {exc.start})") from exc


#: Suffixes of an HDF5 table (a pandas HDFStore, as trackpy's ``PandasHDFStore`` writes).
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf")


def table_kind(path: str | os.PathLike[str], *, what: str = "table") -> str:
    """``"parquet"``, ``"hdf5"`` or ``"csv"`` from the suffix of a checked table input."""
    path = input_file(path, what=what, max_bytes=MAX_TABLE_BYTES)
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        return "parquet"
    if suffix in HDF5_SUFFIXES:
        return "hdf5"
    if suffix in (".csv", ".txt", ".tsv", ""):
        return "csv"
    raise InputError(
        f"{what} {path}: unknown table format {suffix!r}; give a .csv, .parquet or .h5"
    )


def _read_hdf5(path: str | os.PathLike[str]) -> pd.DataFrame:
    """An HDF5 table: trackpy's ``PandasHDFStore`` (one node ``Frame_<n>`` per frame, joined
    in frame order) or a store holding one table (``PandasHDFStoreBig``, ``DataFrame.to_hdf``)."""
    import pandas as pd

    with pd.HDFStore(os.fspath(path), mode="r") as store:
        names = list(store.root._v_children)
        frames = sorted(
            (n for n in names if n.startswith("Frame_") and n[6:].isdigit()),
            key=lambda n: int(n[6:]),
        )
        if frames:
            return pd.concat([store.get(n) for n in frames], ignore_index=True)
        keys = store.keys()
        if len(keys) != 1:
            raise InputError(
                f"holds {len(keys)} tables ({', '.join(keys[:4]) or 'none'}); give a store with "
                "one table or trackpy's PandasHDFStore (one Frame_<n> node per frame)"
            )
        frame = store.get(keys[0])
    if not isinstance(frame, pd.DataFrame):
        raise InputError(f"holds a {type(frame).__name__}, not a table")
    return frame.reset_index(drop=True)


def parquet_columns(path: str | os.PathLike[str], *, what: str = "table") -> list[str]:
    """The column names of a Parquet input, from its schema alone (see :func:`input_file`).

    Raises
    ------
    InputError
        The file is not a bounded regular file or not a readable Parquet file.
    """
    import pyarrow.parquet as pq  # here: the command line starts without it

    path = input_file(path, what=what, max_bytes=MAX_TABLE_BYTES)
    try:
        with open(path, "rb") as handle:  # pyarrow cannot open a path that is not UTF-8
            return list(pq.read_schema(handle).names)
    except MemoryError:
        raise
    except Exception as exc:  # pyarrow raises several types for a damaged file
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{what} {path} is not a readable Parquet file: {reason}") from exc


def read_table(
    path: str | os.PathLike[str],
    *,
    what: str = "table",
    columns: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Read a CSV, Parquet or HDF5 input (see :func:`table_kind`) into a DataFrame.

    Parameters
    ----------
    path : path
        The file: ``.parquet`` / ``.pq`` is Parquet, ``.h5`` / ``.hdf5`` / ``.hdf`` an HDF5
        store (trackpy's ``PandasHDFStore`` or a store of one table), anything else CSV.
    what : str
        What the file is, for messages.
    columns : sequence of str, optional
        Read only these columns of a Parquet file (all of a CSV are parsed).

    Raises
    ------
    InputError
        The file is not a bounded regular file, or not a readable table of its kind (a ragged
        CSV, a damaged Parquet file, a link to something else); one line that names it.
    """
    import pandas as pd  # here: the command line starts without it

    kind = table_kind(path, what=what)
    try:
        if kind == "hdf5":  # PyTables opens paths only
            frame = _read_hdf5(path)
            if columns is not None:
                frame = frame[[c for c in columns if c in frame.columns]]
        else:
            # through a Python file object: pyarrow cannot open a path that is not UTF-8
            with open(path, "rb") as handle:
                if kind == "parquet":
                    frame = pd.read_parquet(
                        handle, columns=None if columns is None else list(columns)
                    )
                else:
                    header = _csv_header(handle)
                    handle.seek(0)
                    frame = pd.read_csv(handle)
    except MemoryError:
        raise
    except InputError as exc:
        raise InputError(f"{what} {path}: {exc}") from None
    except Exception as exc:  # pandas and pyarrow raise many types for a malformed file
        reason = " ".join(str(exc).split()) or type(exc).__name__
        # PyTables puts HDF5's whole back trace first: its last sentence says what is wrong
        reason = reason.split("End of HDF5 error back trace")[-1].strip() or reason
        raise InputError(f"{what} {path} is not a readable {kind.upper()} table: {reason}") from exc
    frame = _checked_columns(frame, path, what)
    if kind == "csv" and not isinstance(frame.index, pd.RangeIndex):
        # pandas takes the first column(s) as an index when rows have more fields than the
        # header, shifting every value one column to the right
        raise InputError(
            f"{what} {path}: its rows have more fields than its header ({len(header)} names); "
            "every row must have one field per column name"
        )
    return frame


def _checked_columns(frame: pd.DataFrame, path: str | os.PathLike[str], what: str) -> pd.DataFrame:
    if not all(isinstance(c, str) for c in frame.columns):  # a MultiIndex, numbers as names
        raise InputError(
            f"{what} {path}: its columns must be plain names, got {list(frame.columns)[:4]}"
        )
    return frame


def _csv_header(handle: BinaryIO) -> list[str]:
    """The column names of a CSV file (its first non-empty line); refuses repeated names,
    which pandas would silently rename (``x``, ``x.1``)."""
    import collections
    import csv
    import io

    text = io.TextIOWrapper(handle, encoding="utf-8-sig", newline="")
    try:
        for row in csv.reader(text):
            if any(cell.strip() for cell in row):
                counts = collections.Counter(name for name in row if name)
                repeated = sorted(name for name, n in counts.items() if n > 1)
                if repeated:
                    raise InputError(
                        f"the column name(s) {', '.join(repeated)} appear more than once in its "
                        "header; give each column once"
                    )
                return row
        return []
    finally:
        text.detach()  # leave the binary handle open for pandas
