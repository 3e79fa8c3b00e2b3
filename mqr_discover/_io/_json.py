"""Strict JSON: one encoder for every file the package writes, one bounded reader for every
JSON or TOML file it is given.

Written files are strict JSON (RFC 8259): a non-finite number is written as ``null``, never as
``NaN`` or ``Infinity``, so that any JSON reader can load them. Read files are bounded: a
regular file of at most :data:`MAX_CONFIG_BYTES`, nesting at most :data:`MAX_DEPTH` deep,
integers of at most :data:`MAX_INT_DIGITS` digits, no ``NaN`` / ``Infinity`` literals and no key
twice in one object; anything else is an :class:`~reference_model.InputError` that names the
file.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from reference_model import InputError

from ._files import MAX_CONFIG_BYTES, read_text

#: Deepest nesting of objects and arrays (tables and arrays in TOML) accepted in an input.
MAX_DEPTH = 32
#: Longest integer literal accepted in an input (int64 has 19 digits).
MAX_INT_DIGITS = 20


def to_jsonable(value: Any) -> Any:
    """``value`` as plain JSON types: mappings to objects with string keys, sequences and arrays
    to lists, numpy scalars to Python numbers, paths to strings, frozen dataclasses to objects,
    and non-finite floats to ``None``."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_jsonable(dataclasses.asdict(value))
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def dumps_json(payload: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of ``payload`` (see :func:`to_jsonable`), ending with a newline."""
    return json.dumps(to_jsonable(payload), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike[str], payload: Any, *, indent: int | None = 2) -> Path:
    """Write ``payload`` as strict JSON to ``path`` (inside a staging directory or through
    :func:`~mqr_discover._io.atomic_file`; this function itself is not atomic)."""
    path = Path(path)
    path.write_text(dumps_json(payload, indent=indent), encoding="utf-8")
    return path


def _check_depth(text: str, where: str, *, toml: bool = False) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` before a recursive parser sees it (a
    linear scan that skips strings and, in TOML, comments)."""
    depth = 0
    quote: str | None = None
    escaped = comment = False
    for char in text:
        if comment:
            comment = char != "\n"
        elif quote is not None:
            if escaped:
                escaped = False
            elif char == "\\" and quote == '"':
                escaped = True
            elif char == quote:
                quote = None
        elif char == '"' or (toml and char == "'"):
            quote = char
        elif toml and char == "#":
            comment = True
        elif char in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                raise InputError(f"{where}: nested more than {MAX_DEPTH} levels deep")
        elif char in "]}":
            depth -= 1


def _refuse_constant(name: str, where: str) -> Any:
    raise InputError(f"{where}: {name} is not a number JSON allows; give a finite value")


def _integer(text: str, where: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise InputError(
            f"{where}: an integer of {len(text.lstrip('-'))} digits; at most "
            f"{MAX_INT_DIGITS} are accepted"
        )
    return int(text)


def _unique_keys(pairs: list[tuple[str, Any]], where: str) -> dict[str, Any]:
    """An object whose keys are all different (Python's reader keeps the last of a repeated
    key without a word, so ``{"mu_r": 1e13, "mu_r": 9e13}`` would silently mean 9e13)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise InputError(f"{where}: the key {key!r} appears more than once in one object")
        out[key] = value
    return out


def _check_integers(value: Any, where: str) -> None:
    """TOML has no hook for integer literals: check the parsed values instead (the message
    names the key, ``axes.frequency_hz.num``)."""
    stack: list[tuple[str, Any]] = [("", value)]
    while stack:
        key, item = stack.pop()
        at = f"{where}: {key}" if key else where
        if isinstance(item, dict):
            stack.extend((f"{key}.{k}" if key else str(k), v) for k, v in item.items())
        elif isinstance(item, list):
            stack.extend((f"{key}[{i}]", v) for i, v in enumerate(item))
        elif isinstance(item, int) and not isinstance(item, bool) and abs(item) >= 2**63:
            raise InputError(f"{at}: the integer {str(item)[:12]}... is too large")
        elif isinstance(item, float) and not math.isfinite(item):
            raise InputError(f"{at}: {item} is not a finite number")


def read_json(
    path: str | os.PathLike[str], *, what: str = "file", max_bytes: int = MAX_CONFIG_BYTES
) -> Any:
    """Parse a JSON input file, bounded as the module docstring says.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for messages (``"parameter file"``, ``"manifest"``).
    max_bytes : int
        Largest accepted size [bytes].

    Raises
    ------
    InputError
        The file is missing, not a regular file, too large, not UTF-8, not JSON, or breaks a
        bound; the message names the file.
    """
    where = str(path)
    text = read_text(path, what=what, max_bytes=max_bytes)
    _check_depth(text, where)
    try:
        return json.loads(
            text,
            parse_constant=lambda name: _refuse_constant(name, where),
            parse_int=lambda digits: _integer(digits, where),
            object_pairs_hook=lambda pairs: _unique_keys(pairs, where),
        )
    except json.JSONDecodeError as exc:
        raise InputError(f"{where} is not valid JSON: {exc}") from exc


def read_toml(
    path: str | os.PathLike[str], *, what: str = "file", max_bytes: int = MAX_CONFIG_BYTES
) -> dict[str, Any]:
    """Parse a TOML input file, bounded as :func:`read_json` (same errors)."""
    where = str(path)
    text = read_text(path, what=what, max_bytes=max_bytes)
    _check_depth(text, where, toml=True)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where} is not valid TOML: {exc}") from exc
    except ValueError as exc:  # an integer literal beyond Python's digit limit
        raise InputError(
            f"{where}: an integer literal too long to read (at most {MAX_INT_DIGITS} digits)"
        ) from exc
    except RecursionError as exc:  # pragma: no cover - the depth check comes first
        raise InputError(f"{where}: nested too deeply") from exc
    _check_integers(data, where)
    return data
