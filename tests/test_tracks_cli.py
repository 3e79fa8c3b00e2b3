"""``mqr-discover tracks`` in-process, on tiny tables."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from helpers import run_cli as run

from mqr_discover import read_initial_conditions
from mqr_discover.tracks import simulate_tracks
from reference_model import CampaignDesign


@pytest.fixture(scope="module")
def tracks_csv(tmp_path_factory):
    """Three simulated rollers at 25 frames/s, 0.65 µm pixels, plus a 4-frame particle."""
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=3).sample(seed=60606)
    table = simulate_tracks(
        initial, frame_interval_s=0.04, n_frames=76, noise_um=0.3, pixel_size_um=0.65, seed=2
    )
    short = pd.DataFrame({"frame": range(4), "particle": 77, "x": 1.0, "y": 2.0})
    path = tmp_path_factory.mktemp("tracks") / "tracks.csv"
    pd.concat([table, short]).assign(mass=1.0).to_csv(path, index=False)
    return path


BASE = ["--frame-interval-s", "0.04", "--pixel-size-um", "0.65", "--frequency-hz", "1.5"]


def test_tracks_infer_writes_a_valid_initial_conditions_file(tracks_csv, tmp_path, capsys):
    out = tmp_path / "out"
    args = ["tracks", "--tracks", str(tracks_csv), *BASE, "--infer", "--fit-window-s", "2"]
    assert run(*args, "--bootstrap", "20", "--quiet", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    assert "3 particle(s) analysed, 1 skipped" in printed and "particle 77" in printed
    table = pd.read_parquet(out / "tracks.parquet")
    assert set(table["particle"]) == {0, 1, 2}
    for col in ("label", "mean_turning_low_deg", "m0_norm_Am2", "psi_err_deg", "predicted_label"):
        assert col in table
    initial = read_initial_conditions(out / "tracks.parquet")
    assert list(initial.roller_id) == [0, 1, 2]
    assert pd.read_csv(out / "skipped.csv")["particle"].tolist() == [77]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["n_analysed"] == 3 and manifest["n_skipped"] == 1
    assert manifest["settings"]["frame_interval_s"] == 0.04
    assert (out / "tracks.png").stat().st_size > 10_000


def test_physics_options_reach_the_manifest(tracks_csv, tmp_path):
    out = tmp_path / "out"
    args = ["tracks", "--tracks", str(tracks_csv), *BASE, "--mobility-roll", "4e13"]
    assert run(*args, "--field-mT", "9", "--bootstrap", "0", "--quiet", "--out", str(out)) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["parameters"]["mu_r"] == 4e13
    assert manifest["settings"]["field_mT"] == 9.0
    assert set(pd.read_parquet(out / "tracks.parquet")["field_mT"]) == {9.0}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t: t.rename(columns={"particle": "id"}), "lacks column(s) particle"),
        (lambda t: t[t.particle == 77], "no particle can be analysed"),
    ],
)
def test_bad_tables_fail_with_one_line_and_no_output(change, message, tracks_csv, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    change(pd.read_csv(tracks_csv)).to_csv(bad, index=False)
    out = tmp_path / "out"
    assert run("tracks", "--tracks", str(bad), *BASE, "--quiet", "--out", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_existing_output_is_kept_without_force(tracks_csv, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    args = ["tracks", "--tracks", str(tracks_csv), *BASE, "--bootstrap", "0", "--quiet"]
    assert run(*args, "--out", str(out)) == 2
    assert "--force" in capsys.readouterr().err
    assert run(*args, "--force", "--out", str(out)) == 0
    assert (out / "tracks.parquet").exists()
