"""The random streams of the tracks stage: one :class:`numpy.random.SeedSequence` per seed,
purpose and particle, so that a particle's random numbers depend on the seed, what they are
for and its id only — never on the other particles, their order or the number of threads."""

from __future__ import annotations

import numpy as np

#: What a stream is for (the first element of its spawn key).
BOOTSTRAP, STARTS, ORIENTATION, RECALIBRATION, CALIBRATION_BOOTSTRAP, RATIO_SEARCH = range(6)
_MASK = 0xFFFF_FFFF_FFFF_FFFF  # ids are int64: their two's complement as a spawn key


def stream(seed: int, purpose: int, *ids: int) -> np.random.Generator:
    """The generator of one purpose (and particle: its recording index and id, as given)."""
    key = (purpose, *(int(i) & _MASK for i in ids))
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
