"""The package's one way to read inputs and write outputs.

- :mod:`._files`: every input is a bounded regular file (:func:`input_file`, :func:`read_text`).
- :mod:`._json`: strict JSON out (:func:`write_json`), bounded JSON and TOML in
  (:func:`read_json`, :func:`read_toml`).
- atomic outputs (:func:`atomic_directory`, :func:`atomic_file`, :func:`check_output`): built
  in a hidden staging sibling, published only when complete, replacing only what this tool wrote.
- :mod:`._durable`: single files written durably into an output that grows while a command
  runs (:func:`replace_file`, :func:`append_line`).
"""

from reference_model import (
    MARKER,
    InputError,
    atomic_directory,
    atomic_file,
    check_output,
    remove_stale_staging,
)

from ._durable import append_line, replace_file
from ._files import MAX_CONFIG_BYTES, MAX_TABLE_BYTES, input_file, read_text, table_kind
from ._json import MAX_DEPTH, dumps_json, read_json, read_toml, to_jsonable, write_json

__all__ = [
    "MARKER",
    "MAX_CONFIG_BYTES",
    "MAX_DEPTH",
    "MAX_TABLE_BYTES",
    "InputError",
    "append_line",
    "atomic_directory",
    "atomic_file",
    "check_output",
    "dumps_json",
    "input_file",
    "read_json",
    "read_text",
    "read_toml",
    "remove_stale_staging",
    "replace_file",
    "table_kind",
    "to_jsonable",
    "write_json",
]
