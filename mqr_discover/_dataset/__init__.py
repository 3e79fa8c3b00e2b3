"""The dataset directory: :class:`Dataset` in memory, :func:`load_dataset` (checked against
its manifest), :class:`DatasetWriter` / :func:`write_dataset` (atomic)."""

from ._dataset import Dataset
from ._read import check_files, check_rollers, check_trajectories, load_dataset, read_manifest
from ._report import format_counts
from ._write import (
    MANIFEST_FILE,
    ROLLERS_FILE,
    TRAJECTORIES_FILE,
    DatasetWriter,
    new_manifest,
    write_dataset,
    write_manifest,
)

__all__ = [
    "MANIFEST_FILE",
    "ROLLERS_FILE",
    "TRAJECTORIES_FILE",
    "Dataset",
    "DatasetWriter",
    "check_files",
    "check_rollers",
    "check_trajectories",
    "format_counts",
    "load_dataset",
    "new_manifest",
    "read_manifest",
    "write_dataset",
    "write_manifest",
]
