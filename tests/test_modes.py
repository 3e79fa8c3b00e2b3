"""Trajectory modes: the streamed features against the same arithmetic on recorded series,
determinism, planted trajectories of every mode (through the kernels' feature arithmetic and
through ``tracks``), and the campaign's mode outputs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binom

from mqr_discover import TracksSettings, analyze_tracks
from mqr_discover.campaign import PRESETS, generate
from mqr_discover.modes import MODE_STATEMENTS, PLANTED_MODES, mode_table, planted_path
from mqr_discover.modes._comparison import compare_modes
from reference_model import (
    MODE_NAMES,
    MODES_OF_LABEL,
    CampaignDesign,
    classify,
    classify_modes,
    mean_turning_angle,
    rollers_frame,
    series_features,
    simulate,
    simulate_trajectories,
)

FREQUENCIES = (0.46, 1.0, 2.0)
#: The issue's bar: at least 98 % right; allowed errors at the 99.9 % binomial quantile.
RATE = 0.02


def _allowed(n: int) -> float:
    return float(binom.ppf(0.999, n, RATE))


@pytest.fixture(scope="module")
def rollers():  # type: ignore[no-untyped-def]
    return CampaignDesign(frequencies_hz=(0.46, 1.5, 2.5), n_per_frequency=120).sample(seed=27)


def test_streamed_features_equal_the_series_arithmetic(rollers) -> None:  # type: ignore[no-untyped-def]
    result = simulate(rollers, n_threads=1)
    kept = simulate_trajectories(rollers.take(slice(0, 40)))
    assert kept.features is not None and result.features is not None
    np.testing.assert_array_equal(kept.features, result.features[:40])
    for k in range(40):
        f = float(rollers.frequency_hz[k])
        np.testing.assert_array_equal(
            series_features(kept.velocity_m_s[k], 0.01, f), result.features[k]
        )


def test_modes_do_not_depend_on_threads_or_chunks(rollers) -> None:  # type: ignore[no-untyped-def]
    one = simulate(rollers, n_threads=1)
    two = simulate(rollers, n_threads=2, chunk_size=29)
    assert one.features is not None and two.features is not None
    np.testing.assert_array_equal(one.features, two.features)
    np.testing.assert_array_equal(one.mode, two.mode)
    again = simulate(
        CampaignDesign(frequencies_hz=(0.46, 1.5, 2.5), n_per_frequency=120).sample(seed=27),
        n_threads=2,
    )
    np.testing.assert_array_equal(one.mode, again.mode)


def test_modes_refine_the_labels(rollers) -> None:  # type: ignore[no-untyped-def]
    frame = rollers_frame(simulate(rollers))
    for label, modes in MODES_OF_LABEL.items():
        assert set(frame.loc[frame["label"] == label, "mode"].astype(str)) <= set(modes)


def _streamed_mode(velocity: np.ndarray, interval: float, f: float) -> str:
    n = len(velocity) - 1
    feat = series_features(velocity, interval, f, speed_unit_per_um_s=1.0)
    theta = mean_turning_angle(velocity)
    code = classify_modes(feat[None], [theta], [classify(theta)], [f], n * interval, n)
    return MODE_NAMES[int(code[0])]


def test_planted_trajectories_through_the_streamed_features() -> None:
    """Velocities every 10 ms (the label interval) with white noise of 0.05 µm/s; the rule's
    dead band at 10 ms is a turn of 2π f × 5° × 10 ms, which larger white noise at this
    interval exceeds (tracked positions are smoothed first: the next test)."""
    rng = np.random.default_rng(2027)
    t = np.arange(1001) * 0.01
    wrong, n = 0, 0
    for f in FREQUENCIES:
        for kind, want in PLANTED_MODES.items():
            for _ in range(40):
                _, vel = planted_path(kind, t, f, rng)
                got = _streamed_mode(vel + rng.normal(0, 0.05, vel.shape), 0.01, f)
                wrong += got != want
                n += 1
    assert wrong <= _allowed(n), f"{wrong} of {n} planted trajectories misnamed"


@pytest.mark.slow
def test_planted_trajectories_through_tracks() -> None:
    """Positions at 25 frames/s with 0.3 µm tracking noise, through ``analyze_tracks``."""
    rng = np.random.default_rng(27)
    t = np.arange(251) * 0.04
    wrong, n = 0, 0
    for f in FREQUENCIES:
        tables, want = [], []
        for kind, mode in PLANTED_MODES.items():
            for _ in range(15):
                pos, _ = planted_path(kind, t, f, rng)
                xy = pos + rng.normal(0, 0.3, pos.shape)
                tables.append(
                    pd.DataFrame(
                        {
                            "frame": np.arange(len(t)),
                            "particle": len(want),
                            "x": xy[:, 0],
                            "y": xy[:, 1],
                        }
                    )
                )
                want.append(mode)
        res = analyze_tracks(pd.concat(tables), TracksSettings(0.04, 1.0, f, n_bootstrap=0))
        got = res.table.set_index("particle").loc[np.arange(len(want)), "mode"].to_numpy()
        wrong += int(np.sum(got != np.asarray(want)))
        n += len(want)
    assert wrong <= _allowed(n), f"{wrong} of {n} planted tracks misnamed"


def test_mode_table_counts_and_intervals(rollers) -> None:  # type: ignore[no-untyped-def]
    frame = rollers_frame(simulate(rollers))
    table = mode_table(frame)
    assert (table[list(MODE_NAMES)].sum(axis=1) == table["total"]).all()
    assert (table["total"] == 120).all()
    for mode in MODE_NAMES:
        assert (table[f"{mode}_low_pct"] <= table[f"{mode}_pct"] + 1e-12).all()
        assert (table[f"{mode}_pct"] <= table[f"{mode}_high_pct"] + 1e-12).all()


def _rows(f: float, label: str, modes: list[str], speed: float = 100.0) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "frequency_hz": f,
            "field_mT": 11.2,
            "label": label,
            "mode": modes,
            "mean_speed_um_s": speed,
            "speed_minima": 12,
            "stops": 10,
        }
    )


def test_verdicts_come_out_either_way() -> None:
    loops = pd.concat(
        [_rows(0.46, "anomalous", ["loop"] * 5), _rows(0.46, "regular", ["circular"])]
    )
    wavy = pd.concat([_rows(0.46, "anomalous", ["wavy"] * 5), _rows(0.46, "regular", ["circular"])])
    status = {e["statement"]: e["status"] for e in compare_modes(loops)}
    assert status["anomalous_0.46"] == "agrees"
    assert {e["statement"]: e["status"] for e in compare_modes(wavy)}["anomalous_0.46"] == "differs"
    assert status["anomalous_0.86"] == "no-statement"  # not simulated
    stops = _rows(0.86, "anomalous", ["wavy"] * 30, speed=40.0)
    moving = stops.assign(stops=0, mean_speed_um_s=150.0)
    assert {e["statement"]: e["status"] for e in compare_modes(stops)}["fig2_stops"] == "agrees"
    got = {e["statement"]: e["status"] for e in compare_modes(moving)}
    assert got["fig2_stops"] == "differs" and got["fig2_speeds"] == "differs"


def _polygon_status(anomalous_sharp: list[int], regular_sharp: list[int]) -> str:
    frame = pd.concat(
        [
            _rows(1.0, "anomalous", ["wavy"] * len(anomalous_sharp)).assign(
                sharp_turns=anomalous_sharp
            ),
            _rows(1.0, "regular", ["circular"] * len(regular_sharp)).assign(
                sharp_turns=regular_sharp
            ),
        ]
    )
    entry = {e["statement"]: e for e in compare_modes(frame)}["regular_circular"]
    return next(p["status"] for p in entry["parts"] if p["part"] == "polygon")


def test_the_polygon_statement_is_decided_on_the_corners_either_way() -> None:
    assert _polygon_status([2] * 30 + [0] * 5, [0] * 60 + [1] * 2) == "agrees"
    assert _polygon_status([1] * 12 + [0] * 28, [0] * 80) == "partly"
    assert _polygon_status([0] * 30 + [1], [0] * 60 + [1] * 2) == "differs"


def test_generate_writes_the_mode_outputs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    preset = PRESETS["quick"].with_overrides(n_per_frequency=40, keep_per_frequency=1)
    out = tmp_path / "run"
    generate(out, preset, seed=5, n_threads=1)
    rollers = pd.read_parquet(out / "rollers.parquet")
    assert set(rollers["mode"].astype(str)) <= set(MODE_NAMES)
    entries = json.loads((out / "modes_comparison.json").read_text())
    assert [e["statement"] for e in entries] == list(MODE_STATEMENTS)
    keys = {"model", "statement", "label", "paper", "status", "reason", "parts", "source"}
    assert all(keys <= set(e) for e in entries)
    assert all(
        e["status"] in ("agrees", "close", "partly", "differs", "no-statement") for e in entries
    )
    assert (out / "modes.png").stat().st_size > 0
    table = pd.read_csv(out / "modes.csv")
    assert table["total"].sum() == len(rollers)


def test_the_mode_outputs_read_the_roller_table_as_pandas_does(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The batch-wise reader (for memory) gives the frame a whole-table read gives, across
    batch boundaries, and the few rows a filter asks for."""
    from mqr_discover.modes import _report
    from mqr_discover.modes._table import MODE_EXAMPLE_COLUMNS, MODE_INPUT_COLUMNS

    preset = PRESETS["quick"].with_overrides(n_per_frequency=700, keep_per_frequency=0)
    out = tmp_path / "run"
    generate(out, preset, seed=6, n_threads=1)
    path = out / "rollers.parquet"
    monkeypatch.setattr(_report, "ROW_BATCH", 500)  # several batches, the last one short
    got = _report._read_columns(path, MODE_INPUT_COLUMNS)
    whole = pd.read_parquet(path, columns=list(MODE_INPUT_COLUMNS) + list(MODE_EXAMPLE_COLUMNS))
    assert len(whole) > 3 * 500 and len(whole) % 500
    pd.testing.assert_frame_equal(got, whole[list(MODE_INPUT_COLUMNS)])
    ids = whole["roller_id"].iloc[[3, 1700, len(whole) - 1]].tolist()
    columns = ("roller_id", *MODE_EXAMPLE_COLUMNS)
    few = _report._read_columns(path, columns, filters=[("roller_id", "in", ids)])
    expected = whole[whole["roller_id"].isin(ids)][list(columns)].reset_index(drop=True)
    pd.testing.assert_frame_equal(few.reset_index(drop=True), expected)


def test_fig2_statements_against_a_tracks_output() -> None:
    """Simulated anomalous rollers at 0.86 Hz, tracked at 25 frames/s: the tracks table
    carries the speed events, and the Fig. 2 statements are decided on it as on a campaign."""
    from mqr_discover import simulate_tracks

    initial = CampaignDesign(frequencies_hz=(0.86,), n_per_frequency=3000).sample(seed=86)
    result = simulate(initial)
    anomalous = initial.take(np.flatnonzero(result.label == 1)[:12])
    table = simulate_tracks(anomalous, frame_interval_s=0.04, n_frames=251, noise_um=0.3, seed=1)
    res = analyze_tracks(table, TracksSettings(0.04, 1.0, 0.86, n_bootstrap=0))
    rows = res.table
    assert {"mode", "speed_minima", "stops"} <= set(rows.columns)
    got = {e["statement"]: e for e in compare_modes(rows, model="tracks")}
    assert got["fig2_stops"]["status"] in ("agrees", "partly", "differs")
    assert "0.86 Hz" in got["fig2_speeds"]["reason"]
    assert got["anomalous_0.2"]["status"] == "no-statement"
