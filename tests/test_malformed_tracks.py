"""Hostile and careless inputs to ``mqr-discover tracks`` (the malformed-input corpus): each is
refused at once with one line that says what is wrong and what would be valid, writes nothing
and touches no other file; or, where one particle is at fault, is that particle's outcome.
Each case is tried as reported and in a variant."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import forbidden_kernels
from helpers import run_cli as run
from malformed import assert_one_line_error, not_a_regular_file, snapshot

from mqr_discover import read_initial_conditions
from mqr_discover.tracks import TracksSettings, analyze_tracks, simulate_tracks
from reference_model import CampaignDesign

DT, PIXEL = 0.04, 0.65
BASE = ["--frame-interval-s", str(DT), "--pixel-size-um", str(PIXEL), "--frequency-hz", "1.5"]


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> pd.DataFrame:
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=2).sample(seed=141421)
    return simulate_tracks(
        initial, frame_interval_s=DT, n_frames=40, noise_um=0.3, pixel_size_um=PIXEL, seed=1
    )


def refused(tmp_path: Path, capsys, *args: str, expected: tuple[str, ...] = ()) -> str:
    """``tracks ARGS`` exits 2 before any simulation with one error line, writing nothing."""
    before = snapshot(tmp_path)
    with forbidden_kernels():  # refused before the work
        assert run("tracks", *args, "--quiet", "--out", str(tmp_path / "never")) == 2
    line = assert_one_line_error(capsys.readouterr().err, *expected)
    assert snapshot(tmp_path) == before
    return line


def analysed(tmp_path: Path, table: str) -> Path:
    """``tracks`` on a table whose bad particles are only theirs to fail: exit 0; the output."""
    out = tmp_path / "out"
    assert (
        run("tracks", "--tracks", table, *BASE, "--bootstrap", "0", "--quiet", "--out", str(out))
        == 0
    )
    return out


def _csv(tmp_path: Path, table: pd.DataFrame, name: str = "t.csv") -> str:
    path = tmp_path / name
    table.to_csv(path, index=False)
    return str(path)


# --- files -------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_a_table_that_is_not_a_regular_file(kind, tmp_path, capsys):
    path, expected = not_a_regular_file(kind, tmp_path / "t.csv")
    refused(tmp_path, capsys, "--tracks", str(path), *BASE, expected=(str(path), expected))


@pytest.mark.parametrize("extra", [",5", ",5,6,7"])
def test_a_ragged_csv_is_one_line(extra, good, tmp_path, capsys):
    path = Path(_csv(tmp_path, good))
    lines = path.read_text().splitlines()
    lines[3] += extra
    path.write_text("\n".join(lines) + "\n")
    refused(tmp_path, capsys, "--tracks", str(path), *BASE, expected=("not a readable CSV", "line"))


@pytest.mark.parametrize("target", ["binary", "png"])
def test_a_symlink_to_a_non_table_is_one_line(target, tmp_path, capsys):
    data = tmp_path / "data"
    data.write_bytes(
        bytes(range(256)) * 64 if target == "binary" else b"\x89PNG\r\n\x1a\n" + b"\x00" * 500
    )
    link = tmp_path / "t.csv"
    link.symlink_to(data)
    refused(tmp_path, capsys, "--tracks", str(link), *BASE, expected=(str(link),))


# --- values in the table -----------------------------------------------------------------


@pytest.mark.parametrize("ep", [-1.0, -1e-9, -4272.0, np.nan])
def test_a_negative_or_missing_ep_is_unknown_and_counted(ep, good, tmp_path, capsys):
    """trackpy writes a negative ep where its background estimate exceeds the signal: that
    localisation's uncertainty is unknown, the table is trackpy's own and is analysed."""
    table = good.assign(ep=0.1)
    table.loc[[5, 6, 40], "ep"] = ep
    out = analysed(tmp_path, _csv(tmp_path, table))
    printed = capsys.readouterr().out
    assert "ep unknown" in printed and "for 3 of" in printed
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["n_ep_unknown"] == 3
    result = pd.read_parquet(out / "tracks.parquet")
    assert int(result["n_ep_unknown"].sum()) == 3
    # the known ep still sets the noise where it agrees with the track's own estimate
    assert np.all(result["noise_ep_um"] > 0)


def test_particle_ids_up_to_two_to_the_53_stay_exact(good, tmp_path, capsys):
    """The largest ids of the one id rule (reference_model.MAX_ROLLER_ID) stay exact, and
    tracks.parquet with them is an initial-conditions file."""
    big = 2**53
    table = good.copy()
    ids = sorted(table["particle"].unique())
    table["particle"] = table["particle"].map({ids[0]: big, ids[1]: -big})
    out = tmp_path / "out"
    assert (
        run(
            "tracks",
            "--tracks",
            _csv(tmp_path, table),
            *BASE,
            "--infer",
            "--fit-window-s",
            "1",
            "--starts",
            "8",
            "--bootstrap",
            "0",
            "--quiet",
            "--out",
            str(out),
        )
        == 0
    )
    capsys.readouterr()
    result = pd.read_parquet(out / "tracks.parquet")
    assert sorted(result["particle"]) == [-big, big]
    assert sorted(read_initial_conditions(out / "tracks.parquet").roller_id) == [-big, big]


@pytest.mark.parametrize("value", [str(2**53 + 1), str(-(2**53) - 1), str(2**63 - 1)])
def test_particle_ids_beyond_the_id_rule_are_refused(value, good, tmp_path, capsys):
    """Ids beyond 2^53 were kept, and tracks.parquet was then no initial-conditions file."""
    table = good.astype({"particle": object})
    table.loc[table.index[:40], "particle"] = value
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, table),
        *BASE,
        expected=("column particle", value, "2^53", "initial-conditions"),
    )


@pytest.mark.parametrize("value", ["9007199254740993.0", "1e17"])
def test_particle_ids_written_as_floats_beyond_two_to_the_53_are_refused(
    value, good, tmp_path, capsys
):
    table = good.astype({"particle": object})
    table.loc[table.index[:40], "particle"] = value
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, table),
        *BASE,
        expected=("column particle", "2^53"),
    )


@pytest.mark.parametrize("frame", [str(2**63 + 5), str(10**10)])
def test_frame_numbers_out_of_range_are_refused(frame, good, tmp_path, capsys):
    table = good.astype({"frame": object})
    table.loc[3, "frame"] = frame
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, table),
        *BASE,
        expected=("column frame", "outside"),
    )


def test_an_integer_beyond_float64_in_a_position_is_that_particles_error(good, tmp_path, capsys):
    """A 400-digit x in a CSV was an OverflowError (an internal error) for the whole run."""
    table = good.astype(str)  # written as it stands: a CSV holds any number of digits
    victim = table["particle"] == table["particle"].iloc[0]
    table.loc[table.index[victim][3], "x"] = "9" * 400
    out = analysed(tmp_path, _csv(tmp_path, table))
    assert "beyond" in capsys.readouterr().out
    assert len(pd.read_parquet(out / "tracks.parquet")) == 1
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, table[victim], "one.csv"),
        *BASE,
        expected=("no particle can be analysed", "beyond", "inf"),
    )


@pytest.mark.parametrize("column", ["frame", "particle"])
def test_a_missing_value_in_a_nullable_integer_column_is_refused(column, good, tmp_path, capsys):
    """pandas' nullable Int64 with one missing frame was an internal error."""
    table = good.astype({column: "Int64"})
    table.loc[4, column] = pd.NA
    path = tmp_path / "t.parquet"
    table.to_parquet(path, index=False)
    refused(
        tmp_path, capsys, "--tracks", str(path), *BASE, expected=(f"column {column}", "missing")
    )


def test_a_table_whose_columns_are_not_plain_names_is_refused(good, tmp_path, capsys):
    """A Parquet file with MultiIndex columns was an internal error (AttributeError)."""
    table = good.copy()
    table.columns = pd.MultiIndex.from_product([list(good.columns), ["a"]])
    path = tmp_path / "t.parquet"
    table.to_parquet(path)
    refused(
        tmp_path,
        capsys,
        "--tracks",
        str(path),
        *BASE,
        expected=("its columns must be plain names", "frame"),
    )


@pytest.mark.parametrize("scale", [1e300, 1e20])
def test_huge_coordinates_are_that_particles_error(scale, good, tmp_path, capsys):
    table = good.copy()
    victim = table["particle"] == table["particle"].iloc[0]
    table.loc[victim, ["x", "y"]] *= scale
    out = analysed(tmp_path, _csv(tmp_path, table))
    printed = capsys.readouterr().out
    assert "beyond" in printed and "--pixel-size-um" in printed
    assert len(pd.read_parquet(out / "tracks.parquet")) == 1
    # and when every particle is so, the run says so
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, good.assign(x=good.x * scale), "all.csv"),
        *BASE,
        expected=("no particle can be analysed", "beyond"),
    )


def test_a_particle_that_never_moves_is_straight():
    table = pd.DataFrame({"frame": np.arange(60), "particle": 1, "x": 1234.5678, "y": 0.1})
    row = analyze_tracks(table, TracksSettings(DT, PIXEL, 1.5)).table.iloc[0]
    assert row["label"] == "straight" and row["mean_turning_deg"] == 0.0


# --- options -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("option", "value", "expected"),
    [
        ("--frame-interval-s", "1e-300", ("--frame-interval-s", "1e-06 to 60")),
        ("--frame-interval-s", "1e9", ("--frame-interval-s",)),
        ("--pixel-size-um", "1e308", ("--pixel-size-um", "0.0001 to 10000")),
        ("--pixel-size-um", "1e-30", ("--pixel-size-um",)),
        ("--frequency-hz", "1e300", ("--frequency-hz",)),
        ("--bootstrap", "-1", ("--bootstrap",)),
        ("--field-phase-deg", "nan", ("--field-phase-deg",)),
        ("--field-phase-deg", "sideways", ("--field-phase-deg",)),
    ],
)
def test_absurd_scales_are_refused_up_front(option, value, expected, good, tmp_path, capsys):
    args = [a for a in BASE]
    if option in args:
        args[args.index(option) + 1] = value
    else:
        args += [option, value]
    refused(tmp_path, capsys, "--tracks", _csv(tmp_path, good), *args, expected=expected)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--infer", "--starts", "1000000000"], ("--starts", "at most")),
        (["--infer", "--starts", "3000000"], ("--starts", "at most")),
        (["--bootstrap", "100000000"], ("--bootstrap",)),
        (["--bootstrap", "1000000"], ("--bootstrap", "GB", "at most")),
    ],
)
def test_sizes_are_bounded_from_memory_before_any_work(args, expected, good, tmp_path, capsys):
    refused(tmp_path, capsys, "--tracks", _csv(tmp_path, good), *BASE, *args, expected=expected)


@pytest.mark.parametrize("window", ["1e-9", "0.1"])
def test_a_fitting_window_too_short_names_the_option_and_the_range(window, good, tmp_path, capsys):
    line = refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, good),
        *BASE,
        "--infer",
        "--fit-window-s",
        window,
        expected=("--fit-window-s",),
    )
    assert "at least" in line or "from" in line
    assert "duration_s" not in line


@pytest.mark.parametrize("value", ["nan", "1.5", "inf", "99999999999999999999999", str(2**53 + 1)])
def test_figure_particles_must_be_whole_ids(value, good, tmp_path, capsys):
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, good),
        *BASE,
        "--figure-particles",
        value,
        expected=("--figure-particles",),
    )


def test_figure_particles_not_in_the_table(good, tmp_path, capsys):
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, good),
        *BASE,
        "--figure-particles",
        "123456",
        expected=("--figure-particles", "123456"),
    )


def test_mirror_y_contradicting_y_axis(good, tmp_path, capsys):
    refused(
        tmp_path,
        capsys,
        "--tracks",
        _csv(tmp_path, good),
        *BASE,
        "--mirror-y",
        "--y-axis",
        "up",
        expected=("--mirror-y", "--y-axis"),
    )


@pytest.mark.parametrize("fps", ["nan", "inf", "1e-300", "0"])
def test_a_frame_rate_out_of_range_is_one_line(fps, good, tmp_path, capsys):
    rest = BASE[2:]  # all but the frame interval
    refused(
        tmp_path, capsys, "--tracks", _csv(tmp_path, good), "--fps", fps, *rest, expected=("--fps",)
    )


def test_a_file_that_is_not_hdf5_is_one_line(tmp_path, capsys):
    bad = tmp_path / "linked.h5"
    bad.write_text("frame,particle,x,y\n")
    refused(tmp_path, capsys, "--tracks", str(bad), *BASE, expected=(str(bad), "HDF5"))


# --- plausibility: options that run but are likely slips ------------------------------------


def _warned(tmp_path: Path, capsys, table: str, *args: str, quiet: bool) -> tuple[str, str]:
    """``tracks`` exits 0; its (stdout, stderr). Warnings go to stderr, ``--quiet`` or not."""
    out = tmp_path / ("q" if quiet else "v")
    assert (
        run(
            "tracks",
            "--tracks",
            table,
            *args,
            "--bootstrap",
            "0",
            *(["--quiet"] if quiet else []),
            "--out",
            str(out),
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "warning" not in captured.out, captured.out
    return captured.out, captured.err


def _options(**changes: str) -> list[str]:
    values = {"--frame-interval-s": str(DT), "--pixel-size-um": str(PIXEL), "--frequency-hz": "1.5"}
    values.update(changes)
    return [x for kv in values.items() for x in kv]


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        (
            {"--field-mT": "112"},
            "--field-mT 112 mT is outside the 0.1 to 100 mT of these experiments: typed in gauss? (112 G is 11.2 mT)",
        ),
        ({"--frame-interval-s": "25"}, "is 25 the frame rate? (--fps 25 gives"),
        ({"--pixel-size-um": "650"}, "is the pixel size in nm? (--pixel-size-um 0.65 gives"),
    ],
)
def test_implausible_options_are_warned_on_stderr_naming_the_slip(
    good, tmp_path, capsys, changes, expected
):
    table = _csv(tmp_path, good)
    for quiet in (True, False):
        _, err = _warned(tmp_path, capsys, table, *_options(**changes), quiet=quiet)
        lines = [line for line in err.splitlines() if expected in line]
        assert len(lines) == 1 and lines[0].startswith("mqr-discover: warning: "), err


def test_the_plausible_options_warn_about_nothing(good, tmp_path, capsys):
    _, err = _warned(tmp_path, capsys, _csv(tmp_path, good), *_options(), quiet=True)
    assert "warning" not in err, err


def test_a_jump_inside_a_track_skips_the_particle_naming_it_and_the_frame(good, tmp_path, capsys):
    table = good.copy()
    first = sorted(table["particle"].unique())[0]
    rows = table.index[(table["particle"] == first) & (table["frame"] >= 20)]
    table.loc[rows, "x"] += 2000.0  # another particle linked in from frame 20 on
    _, err = _warned(tmp_path, capsys, _csv(tmp_path, table), *_options(), quiet=True)
    line = next(line for line in err.splitlines() if "jumps" in line)
    assert line.startswith("mqr-discover: warning: ") and f"particle {first}" in line
    assert "at frame 20" in line and "skipped" in line
    skipped = pd.read_csv(tmp_path / "q" / "skipped.csv")
    assert first in skipped["particle"].to_numpy()
    assert first not in pd.read_parquet(tmp_path / "q" / "tracks.parquet")["particle"].to_numpy()


def test_a_field_given_twice_is_refused(good, tmp_path, capsys):
    """--field-mT silently replaced the field of --parameters."""
    path = tmp_path / "p.json"
    path.write_text(
        json.dumps(
            {
                "parameters": {
                    "radius_m": 10.8e-6,
                    "field_T": 6e-3,
                    "mu_r": 5e13,
                    "mu_perp": 5e13,
                    "mu_t": 5e13,
                }
            }
        )
    )
    table = _csv(tmp_path, good)
    refused(
        tmp_path,
        capsys,
        "--tracks",
        table,
        *BASE,
        "--parameters",
        str(path),
        "--field-mT",
        "11.2",
        "--infer",
        expected=("fix the field at 6 mT", "--field-mT gives 11.2 mT", "give one or the other"),
    )


def test_calibrate_tracks_names_a_recording_it_drops():
    """A recording whose particles were all left out informed nothing, and nothing said so."""
    from types import SimpleNamespace as Outcome

    from mqr_discover.cli._calibrate import dropped_recordings

    particles = [
        Outcome(recording=0, informs=True, reason=None),
        Outcome(recording=1, informs=False, reason="beyond max_particles 2"),
        Outcome(recording=1, informs=False, reason="chi2/dof 40 beyond the inlier bound"),
    ]
    lines = dropped_recordings(["runs/a", "runs/b"], particles)
    assert len(lines) == 1
    assert "recording runs/b was dropped" in lines[0] and "2 particle(s)" in lines[0]
    assert "beyond max_particles 2" in lines[0]
    assert dropped_recordings(["runs/a"], particles[:1]) == []
