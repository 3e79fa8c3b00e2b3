"""The statistical check of ``tracks`` on 200 simulated rollers of the paper campaign
(``pytest -m slow tests/test_tracks_slow.py``; ``bench/tracks.py`` runs the same at any size)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom

from mqr_discover.tracks import TracksSettings, analyze_tracks, simulate_tracks
from reference_model import CampaignDesign, simulate


@pytest.mark.slow
def test_labels_and_inferred_states_meet_the_targets():
    initial = CampaignDesign(n_per_frequency=20).sample(seed=8675309)
    truth = simulate(initial)
    parts = []
    for f in sorted(set(initial.frequency_hz)):
        sel = np.flatnonzero(initial.frequency_hz == f)
        table = simulate_tracks(
            initial.take(sel),
            frame_interval_s=0.04,
            n_frames=251,
            noise_um=0.3,
            pixel_size_um=0.65,
            seed=int(100 * f),
        )
        settings = TracksSettings(0.04, 0.65, float(f), infer=True, n_bootstrap=50)
        parts.append(analyze_tracks(table, settings).table)
    r = pd.concat(parts).set_index("particle").loc[initial.roller_id]
    ns = truth.label != 2
    n = int(ns.sum())
    names = truth.label_names
    # each rate at its target, allowing the 99.9 % binomial quantile of misses
    assert np.sum(r["label"].to_numpy()[ns] != names[ns]) <= binom.ppf(0.999, n, 0.02)
    ok = r["converged"].to_numpy(bool)
    assert np.sum(~ok) <= binom.ppf(0.999, len(r), 0.10)
    norm = np.linalg.norm(initial.m0_Am2, axis=1)
    elevation = np.degrees(np.arcsin(initial.m0_Am2[:, 2] / norm))
    assert np.median(np.abs(r["m0_norm_Am2"] / norm - 1)[ok]) <= 0.05
    assert np.median(np.abs(r["m0_elevation_deg"] - elevation)[ok]) <= 3.0
    assert np.median(np.abs(r["v0_um_s"] / initial.v0_um_s - 1)[ok]) <= 0.03
    assert np.sum(r["predicted_label"].to_numpy()[ns] != names[ns]) <= binom.ppf(0.999, n, 0.05)
