"""The package's one way to read inputs and write outputs.

- :mod:`._files`: every input is a bounded regular file (:func:`input_file`, :func:`read_text`);
  an output's tables are recorded in its manifest and checked when it is read
  (:func:`record_files`, :func:`verify_files`).
- :mod:`._json`: strict JSON out (:func:`write_json`), bounded JSON and TOML in
  (:func:`read_json`, :func:`read_toml`).
- :mod:`._atomic`: atomic outputs (:func:`atomic_directory`, :func:`atomic_file`,
  :func:`check_output`): built in a hidden staging sibling, flushed, published only when
  complete, replacing only what this tool wrote and never an input (:mod:`._registry`).
- :mod:`._durable`: single files written durably into an output that grows while a command
  runs (:func:`replace_file`, :func:`append_line`).
- :mod:`._provenance`: the package version, time stamps and the environment of every output.
"""

from reference_model import InputError

from ._atomic import (
    MARKER,
    atomic_directory,
    atomic_file,
    check_output,
    remove_stale_staging,
    write_csv,
    written_here,
)
from ._durable import append_line, replace_file
from ._files import (
    MAX_CONFIG_BYTES,
    MAX_TABLE_BYTES,
    file_digest,
    input_file,
    parquet_columns,
    read_table,
    read_text,
    record_files,
    table_kind,
    verify_files,
)
from ._json import MAX_DEPTH, dumps_json, read_json, read_toml, to_jsonable, write_json
from ._provenance import PACKAGE, environment, package_version, run_provenance, utc_now
from ._registry import inputs_read, own_files, reading_inputs, register_input

__all__ = [
    "MARKER",
    "MAX_CONFIG_BYTES",
    "MAX_DEPTH",
    "MAX_TABLE_BYTES",
    "PACKAGE",
    "InputError",
    "append_line",
    "atomic_directory",
    "atomic_file",
    "check_output",
    "dumps_json",
    "environment",
    "file_digest",
    "input_file",
    "inputs_read",
    "own_files",
    "package_version",
    "parquet_columns",
    "read_json",
    "read_table",
    "read_text",
    "read_toml",
    "reading_inputs",
    "record_files",
    "register_input",
    "remove_stale_staging",
    "replace_file",
    "run_provenance",
    "table_kind",
    "to_jsonable",
    "utc_now",
    "verify_files",
    "write_csv",
    "write_json",
    "written_here",
]
