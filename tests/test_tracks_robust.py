"""One bad particle never decides the run: a still particle, one flying straight at 2 mm/s and
one jumping at random, added to a table, leave every other particle's result as it was; a fit
that fails or runs out of time is that particle's outcome, with its reason."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from mqr_discover.tracks import InferSettings, TracksSettings, analyze_tracks, simulate_tracks
from mqr_discover.tracks import _run as tracks_run
from mqr_discover.tracks._infer import FitFailedError
from reference_model import CampaignDesign

DT, PIXEL = 0.04, 0.65
N = 101


@pytest.fixture(scope="module")
def table():
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=3).sample(seed=16180)
    return simulate_tracks(
        initial, frame_interval_s=DT, n_frames=N, noise_um=0.3, pixel_size_um=PIXEL, seed=3
    )


def _intruders(rng: np.random.Generator) -> pd.DataFrame:
    frames = np.arange(N)
    still = pd.DataFrame({"frame": frames, "particle": 9001, "x": 800.0, "y": 900.0})
    flying = pd.DataFrame(
        {"frame": frames, "particle": 9002, "x": 100.0 + 2000.0 * DT * frames / PIXEL, "y": 50.0}
    )
    jumping = pd.DataFrame(
        {
            "frame": frames,
            "particle": 9003,
            "x": rng.uniform(0, 3000, N),
            "y": rng.uniform(0, 3000, N),
        }
    )
    return pd.concat([still, flying, jumping], ignore_index=True)


def test_intruders_leave_the_others_unchanged_and_the_run_succeeds(table, tmp_path, capsys):
    plain, mixed = tmp_path / "plain.csv", tmp_path / "mixed.csv"
    table.to_csv(plain, index=False)
    pd.concat([table, _intruders(np.random.default_rng(0))]).to_csv(mixed, index=False)
    base = [
        "tracks",
        "--frame-interval-s",
        str(DT),
        "--pixel-size-um",
        str(PIXEL),
        "--frequency-hz",
        "1.5",
        "--infer",
        "--fit-window-s",
        "2",
        "--bootstrap",
        "30",
        "--quiet",
    ]
    assert run(*base, "--tracks", str(plain), "--out", str(tmp_path / "a")) == 0
    assert run(*base, "--tracks", str(mixed), "--out", str(tmp_path / "b")) == 0
    capsys.readouterr()
    a = pd.read_parquet(tmp_path / "a" / "tracks.parquet").set_index("particle")
    b = pd.read_parquet(tmp_path / "b" / "tracks.parquet").set_index("particle")
    pd.testing.assert_frame_equal(a, b.loc[a.index])
    outcomes = {**b["label"].to_dict()}
    skipped = pd.read_csv(tmp_path / "b" / "skipped.csv").set_index("particle")["reason"].to_dict()
    for pid in (9001, 9002, 9003):
        assert pid in outcomes or pid in skipped  # every intruder has an outcome
    assert outcomes[9001] == "straight" and not b.loc[9001, "label_uncertain"]
    assert outcomes.get(9002, "straight") == "straight"
    manifest = json.loads((tmp_path / "b" / "manifest.json").read_text())
    assert manifest["n_analysed"] + manifest["n_skipped"] == 6


def test_a_failed_fit_is_that_particles_outcome(table, monkeypatch):
    real = tracks_run.fit_track
    victim = int(table["particle"].iloc[0])

    def failing(xy, frames, *args, **kwargs):  # type: ignore[no-untyped-def]
        # the table's y is image rows (the default --y-axis down): the fit sees it negated
        first = table[table.particle == victim][["x", "y"]].iloc[0].to_numpy() * [PIXEL, -PIXEL]
        if len(xy) == N and np.allclose(xy[0], first):
            raise FitFailedError("planted failure")
        return real(xy, frames, *args, **kwargs)

    monkeypatch.setattr(tracks_run, "fit_track", failing)
    settings = TracksSettings(
        DT, PIXEL, 1.5, infer=True, n_bootstrap=0, fit=InferSettings(fit_window_s=2.0)
    )
    result = analyze_tracks(table, settings)
    assert victim not in set(result.table["particle"])
    reasons = {s.particle: s.reason for s in result.skipped}
    assert reasons[victim] == "fit failed: planted failure"
    assert len(result.table) == table["particle"].nunique() - 1


def test_the_time_budget_stops_a_fit_with_its_best_state_and_says_so(table):
    settings = TracksSettings(
        DT,
        PIXEL,
        1.5,
        infer=True,
        n_bootstrap=0,
        fit=InferSettings(fit_window_s=2.0, max_seconds=0.0),
    )
    t = analyze_tracks(table, settings).table
    assert t["fit_status"].str.startswith("time budget of 0 s exceeded").all()
    assert np.isfinite(t["m0_norm_Am2"]).all()  # the best start so far, never NaN


def test_fitted_moments_stay_in_the_physical_range(table):
    """A track the model cannot reproduce (a mirror image) drives the fit to its bounds, never
    to a moment 1000 x the design's largest."""
    mirrored = table.assign(y=-table["y"])
    settings = TracksSettings(
        DT,
        PIXEL,
        1.5,
        infer=True,
        n_bootstrap=0,
        fit=InferSettings(fit_window_s=2.0, n_starts=32, max_rounds=1),
    )
    t = analyze_tracks(mirrored, settings).table
    from mqr_discover.tracks._infer import MOMENT_BOUND_PAM2

    assert (t["m0_norm_Am2"] <= np.sqrt(3) * MOMENT_BOUND_PAM2 * 1e-12 * (1 + 1e-9)).all()
