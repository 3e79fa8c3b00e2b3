"""The protocol every stage's result follows."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Result(Protocol):
    """What every stage returns (:class:`~mqr_discover.sindy.SindyFit`, :class:`~mqr_discover.anomaly.AnomalyFit`,
    ...): a typed, in-memory result that can describe itself and be written.

    - ``summary()`` — the lines the command line prints.
    - ``to_dict()`` — the stage's JSON document (strict JSON types), the same object the saved
      directory holds.
    - ``save(out, *, force=False)`` — write the stage's files into the directory ``out``
      atomically (staging, then rename); ``force`` replaces only an output this tool wrote and
      never one of the result's inputs. Returns the directory.
    """

    def summary(self) -> str: ...

    def to_dict(self) -> dict[str, Any]: ...

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path: ...
