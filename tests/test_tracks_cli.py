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
    assert set(pd.read_parquet(out / "positions.parquet")["particle"]) == {0, 1, 2}
    assert manifest["orientation"]["field_phase_deg"] == 0.0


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


def test_every_default_of_tracks_is_the_librarys():
    """The command line reads its defaults from the settings dataclasses (never retyped)."""
    from mqr_discover.cli._tracks import tracks
    from mqr_discover.tracks import InferSettings, TracksSettings

    library = TracksSettings(frame_interval_s=1.0, pixel_size_um=1.0, frequency_hz=1.0)
    fit = InferSettings()
    expected = {
        "field_phase_deg": library.field_phase_deg,
        "fit_window_s": fit.fit_window_s,
        "starts": fit.n_starts,
        "fit_budget_s": fit.max_seconds,
        "bootstrap": library.n_bootstrap,
        "max_gap_frames": library.max_gap_frames,
        "min_frames": library.min_frames,
        "orientation_particles": library.orientation_particles,
        "seed": library.seed,
    }
    defaults = {p.name: p.default for p in tracks.params}
    for name, value in expected.items():
        assert defaults[name] == value, name
    assert defaults["y_axis"] is None and library.y_axis == "down"  # None: --mirror-y may set it


def test_mirror_y_is_y_axis_down(tracks_csv, tmp_path, capsys):
    flipped = tmp_path / "rows.csv"
    t = pd.read_csv(tracks_csv)
    t.assign(y=-t["y"]).to_csv(flipped, index=False)
    outs = {}
    for name, flag in (("mirror", ["--mirror-y"]), ("down", ["--y-axis", "down"])):
        out = tmp_path / name
        args = ["tracks", "--tracks", str(flipped), *BASE, *flag, "--bootstrap", "0", "--quiet"]
        assert run(*args, "--out", str(out)) == 0
        outs[name] = pd.read_parquet(out / "tracks.parquet")
    capsys.readouterr()
    pd.testing.assert_frame_equal(outs["mirror"], outs["down"])
    plain = tmp_path / "plain"
    assert (
        run(
            "tracks",
            "--tracks",
            str(tracks_csv),
            *BASE,
            "--y-axis",
            "up",
            "--bootstrap",
            "0",
            "--quiet",
            "--out",
            str(plain),
        )
        == 0
    )
    same = pd.read_parquet(plain / "tracks.parquet")
    assert (same["label"] == outs["down"]["label"]).all()
    manifest = json.loads((tmp_path / "down" / "manifest.json").read_text())
    assert (
        manifest["orientation"]["y_axis"] == "down"
        and manifest["orientation"]["y_axis_source"] == "given"
    )


def test_fps_is_the_frame_interval_and_is_given_once(tracks_csv, tmp_path, capsys):
    outs = {}
    for name, rate in (("interval", ["--frame-interval-s", "0.04"]), ("fps", ["--fps", "25"])):
        out = tmp_path / name
        args = ["tracks", "--tracks", str(tracks_csv), *rate, *BASE[2:], "--bootstrap", "0"]
        assert run(*args, "--quiet", "--out", str(out)) == 0
        outs[name] = pd.read_parquet(out / "tracks.parquet")
    pd.testing.assert_frame_equal(outs["interval"], outs["fps"])
    capsys.readouterr()
    for rate in ([], ["--fps", "25", "--frame-interval-s", "0.04"]):
        assert (
            run(
                "tracks",
                "--tracks",
                str(tracks_csv),
                *rate,
                *BASE[2:],
                "--quiet",
                "--out",
                str(tmp_path / "never"),
            )
            == 2
        )
        assert "--fps" in capsys.readouterr().err
    assert not (tmp_path / "never").exists()


# pandas' notice, raised inside trackpy's own put, about a default that will change
@pytest.mark.filterwarnings("ignore:The default value of 'track_times':DeprecationWarning")
def test_trackpys_hdf5_store_is_read_as_its_table(tracks_csv, tmp_path, capsys):
    """trackpy's PandasHDFStore (one node per frame) and a one-table store give the CSV's
    result."""
    tp = pytest.importorskip("trackpy")
    table = pd.read_csv(tracks_csv)
    framewise = tmp_path / "framewise.h5"
    with tp.PandasHDFStore(str(framewise), mode="w") as store:
        for _, frame in table.groupby("frame"):
            store.put(frame)
    single = tmp_path / "single.h5"
    table.to_hdf(single, key="linked", format="table")
    outs = {}
    for name, path in (("csv", tracks_csv), ("framewise", framewise), ("single", single)):
        out = tmp_path / name
        args = ["tracks", "--tracks", str(path), *BASE, "--bootstrap", "0", "--quiet"]
        assert run(*args, "--out", str(out)) == 0
        outs[name] = pd.read_parquet(out / "tracks.parquet")
    capsys.readouterr()
    pd.testing.assert_frame_equal(outs["csv"], outs["framewise"])
    pd.testing.assert_frame_equal(outs["csv"], outs["single"])
    two = tmp_path / "two.h5"
    table.to_hdf(two, key="a", format="table")
    table.to_hdf(two, key="b", format="table")
    assert run("tracks", "--tracks", str(two), *BASE, "--quiet", "--out", str(tmp_path / "no")) == 2
    assert "2 tables" in capsys.readouterr().err
