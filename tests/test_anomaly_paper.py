"""``paper_comparison.md``: every verdict follows from the numbers.

Small synthetic rollers tables with planted label probabilities: each verdict is checked on a
plant that should keep it and on one that should flip it. The paper-campaign check at the end is
slow (run with ``-m slow``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib import resources

import numpy as np
import pandas as pd
import pytest

from mqr_discover.anomaly._paper import (
    CELL_GRIDS,
    TOLERANCES,
    VERDICTS,
    cell_ratios,
    compare,
    load_paper_reported,
    render,
)

FREQS = (0.2, 0.46, 0.86, 1.0, 1.5, 2.0, 2.5, 2.75)
#: Paper-like rates per frequency: peak ≈ 10 % at 1.5 Hz, overall ≈ 3.2 %.
RATE_BY_F = {0.2: 0.005, 0.46: 0.01, 0.86: 0.02, 1.0: 0.03, 1.5: 0.10, 2.0: 0.05, 2.5: 0.03,
             2.75: 0.01}  # fmt: skip
ELEVATION_FOLD = 10.0
SHARE_HIGH = 1 - np.sqrt(0.5)  # fraction of a uniform sphere with |elevation| > 45°


def _campaign(n_per_f: int = 5000, seed: int = 0) -> pd.DataFrame:
    """Initial conditions drawn as the paper's campaign draws them (labels to be planted)."""
    rng = np.random.default_rng(seed)
    n = n_per_f * len(FREQS)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return pd.DataFrame(
        {
            "roller_id": np.arange(n),
            "frequency_hz": np.repeat(FREQS, n_per_f),
            "field_mT": 11.2,
            "m0_norm_Am2": rng.uniform(0.3, 30.0, n) * 1e-12,
            "m0_elevation_deg": np.degrees(np.arcsin(u[:, 2])),
            "m0_azimuth_deg": np.degrees(np.arctan2(u[:, 1], u[:, 0])),
            "v0_um_s": rng.uniform(20.0, 200.0, n),
            "psi_deg": rng.uniform(0.0, 360.0, n),
        }
    )


def _paper_like(r: pd.DataFrame) -> np.ndarray:
    """Anomalous probability with the paper's statements built in (mean 1 in each factor)."""
    base = r["frequency_hz"].map(RATE_BY_F).to_numpy()
    speed = 2 * (r["v0_um_s"].to_numpy() - 20.0) / 180.0
    high = np.abs(r["m0_elevation_deg"].to_numpy()) > 45
    elevation = np.where(high, ELEVATION_FOLD, 1.0) / (SHARE_HIGH * ELEVATION_FOLD + 1 - SHARE_HIGH)
    return base * speed * elevation  # type: ignore[no-any-return]


def _plant(r: pd.DataFrame, p: np.ndarray, seed: int = 1) -> pd.DataFrame:
    """A copy of ``r`` labelled anomalous with probability ``p``; 2 % straight at random."""
    rng = np.random.default_rng(seed)
    u = rng.random(len(r))
    label = np.where(u < p, "anomalous", "regular")
    label[rng.random(len(r)) < 0.02] = "straight"
    return r.assign(label=pd.Categorical(label, categories=["regular", "anomalous", "straight"]))


@pytest.fixture(scope="module")
def campaign() -> pd.DataFrame:
    return _campaign()


@pytest.fixture(scope="module")
def baseline(campaign) -> dict:
    return compare(_plant(campaign, _paper_like(campaign)))


def _replanted(campaign: pd.DataFrame, change: Callable[[pd.DataFrame], np.ndarray]) -> dict:
    return compare(_plant(campaign, np.clip(_paper_like(campaign) * change(campaign), 0, 1)))


def test_paper_figures_come_from_the_data_file():
    paper = load_paper_reported()
    assert (paper.n_anomalous, paper.n_simulated) == (3220, 100_000)
    assert paper.peak_frequency_hz == 1.5 and paper.peak_n_anomalous / paper.peak_n_simulated == 0.1
    assert paper.elevation_fold_range == (5.0, 20.0)
    assert paper.moment_range_pAm2 == pytest.approx((1.0, 30.0))
    assert (paper.speed_trend, paper.direction_trend) == ("rises", "flat")
    assert all(paper.sources[k] for k in ("overall", "peak", "elevation", "moment"))


def test_the_paper_like_plant_agrees_with_every_statement(baseline):
    assert baseline["overall"]["verdict"].startswith(("agrees", "close"))
    assert baseline["peak"]["verdict"].startswith("agrees")
    assert baseline["all_frequencies"]["verdict"].startswith("agrees")
    assert baseline["elevation"]["verdict"].startswith(("agrees", "partly agrees"))
    assert "fold" in baseline["elevation"]["verdict"]
    assert baseline["speed"]["verdict"].startswith("agrees: rises")
    assert baseline["direction"]["verdict"].startswith("agrees: flat")
    assert "flat in the azimuth" in baseline["azimuth"]["verdict"]
    assert baseline["relative_azimuth"]["verdict"].startswith("no dependence")
    assert baseline["moment"]["verdict"].startswith("agrees")


def test_overall_rate_planted_at_ten_percent_is_far(campaign):
    c = compare(_plant(campaign, np.full(len(campaign), 0.10)))
    assert c["overall"]["verdict"].startswith("far")
    assert c["overall"]["sim_pct_of_all"] == pytest.approx(10 * 0.98, abs=0.5)


def test_overall_rate_within_a_quarter_but_beyond_noise_is_close(campaign):
    c = compare(_plant(campaign, np.full(len(campaign), 0.0322 * 1.15 / 0.98)))
    assert c["overall"]["verdict"].startswith("close")
    assert abs(c["overall"]["z_vs_paper"]) > TOLERANCES.z_noise


def test_labels_that_depend_on_psi_are_not_flat(campaign):
    c = _replanted(campaign, lambda r: 1 + 0.9 * np.cos(np.radians(r["psi_deg"].to_numpy())))
    assert c["direction"]["verdict"].startswith("differs: the rate depends on ψ")
    assert c["direction"]["sim_p_value"] < TOLERANCES.alpha_flat
    # the other angle statements are untouched by a plant in ψ alone
    assert "flat in the azimuth" in c["azimuth"]["verdict"]


def test_labels_that_depend_on_the_azimuth_are_not_flat(campaign):
    c = _replanted(campaign, lambda r: 1 + 0.9 * np.sin(np.radians(r["m0_azimuth_deg"].to_numpy())))
    assert "depends on the azimuth" in c["azimuth"]["verdict"]


def test_a_peak_moved_to_two_hertz_differs(campaign):
    f = campaign["frequency_hz"].to_numpy()
    swap = np.where(f == 1.5, 0.5, np.where(f == 2.0, 2.0, 1.0))  # 1.5 Hz 5 %, 2 Hz 10 %
    c = _replanted(campaign, lambda r: swap)
    assert c["peak"]["sim_peak_hz"] == 2.0
    assert c["peak"]["verdict"].startswith("differs: peak at 2 Hz, above 1.5 Hz")


def _exact_counts(r: pd.DataFrame, counts: dict[float, int]) -> pd.DataFrame:
    """Labels with exactly ``counts[f]`` anomalous rollers at frequency f (the first ones drawn:
    the rows are independent draws, so these are a random subset)."""
    f = r["frequency_hz"].to_numpy()
    rank = r.groupby("frequency_hz").cumcount().to_numpy()
    k = np.array([counts[v] for v in f])
    return r.assign(label=np.where(rank < k, "anomalous", "regular").astype(object))


def test_a_peak_next_door_within_noise_agrees_only_within_noise(campaign):
    counts = {f: int(5000 * rate) for f, rate in RATE_BY_F.items()} | {1.5: 480, 2.0: 500}
    c = compare(_exact_counts(campaign, counts))
    assert c["peak"]["sim_peak_hz"] == 2.0
    assert abs(c["peak"]["z_peak_over_paper_peak_hz"]) < TOLERANCES.z_noise
    assert c["peak"]["verdict"].startswith("agrees within sampling noise: peak at 2 Hz, but 1.5")
    counts |= {1.5: 400}  # now 2 Hz is above 1.5 Hz by more than the noise
    assert compare(_exact_counts(campaign, counts))["peak"]["verdict"].startswith("differs")


def test_a_frequency_without_anomalies_differs(campaign):
    c = _replanted(campaign, lambda r: (r["frequency_hz"].to_numpy() != 0.2).astype(float))
    assert c["all_frequencies"]["verdict"].startswith("differs: none at 0.2 Hz")


def test_no_elevation_effect_is_weaker_than_the_paper(campaign):
    high = np.abs(campaign["m0_elevation_deg"].to_numpy()) > 45
    c = _replanted(campaign, lambda r: np.where(high, 1 / ELEVATION_FOLD, 1.0))
    v = c["elevation"]["verdict"]
    assert v.startswith("differs") and v.count("weaker than") == 2
    assert c["elevation"]["sim_fold_interval"][0] < 1 < c["elevation"]["sim_fold_interval"][1]


def test_a_flat_speed_dependence_differs(campaign):
    speed = 2 * (campaign["v0_um_s"].to_numpy() - 20.0) / 180.0
    c = _replanted(campaign, lambda r: 1 / np.maximum(speed, 1e-3))
    assert c["speed"]["verdict"].startswith("differs: flat")


def test_anomalies_confined_to_small_moments_are_narrower(campaign):
    small = campaign["m0_norm_Am2"].to_numpy() < 8e-12
    c = _replanted(campaign, lambda r: small.astype(float))
    assert "narrower: anomalies need |m0| ≲" in c["moment"]["verdict"]
    assert c["moment"]["sim_p95_pAm2"] < 8.0


def test_a_dependence_on_the_relative_azimuth_is_reported(campaign):
    rel = np.cos(np.radians(campaign["m0_azimuth_deg"] - campaign["psi_deg"])).to_numpy()
    c = _replanted(campaign, lambda r: 0.2 + 1.6 * rel**2)
    assert c["relative_azimuth"]["verdict"].startswith("a dependence")
    assert c["direction"]["verdict"].startswith("agrees: flat")  # ψ's marginal stays flat


def test_other_paper_figures_change_the_verdict(campaign, baseline, tmp_path):
    """The verdict follows the data file: a paper that reported 10 % overall is far from 3 %."""
    packaged = resources.files("mqr_discover") / "data" / "paper_reported.json"
    raw = json.loads(packaged.read_text("utf-8"))
    raw["overall"]["n_anomalous"] = 10_000
    path = tmp_path / "paper.json"
    path.write_text(json.dumps(raw))
    other = load_paper_reported(path)
    c = compare(_plant(campaign, _paper_like(campaign)), paper=other)
    assert c["overall"]["verdict"].startswith("far")
    assert "10,000 anomalous of 100,000" in render(c, paper=other)
    assert "3,220 anomalous of 100,000" in render(baseline)


def test_the_report_shows_the_computed_verdicts_and_tolerances(baseline):
    text = render(baseline)
    for key in VERDICTS:
        assert baseline[key]["verdict"].replace("|", r"\|") in text
    assert f"|z| within sampling noise: {TOLERANCES.z_noise:g}" in text
    assert "No classifier" in text and "DESIGN" not in text


def test_cell_ratios_recover_a_planted_contrast_and_never_divide_by_zero():
    r = _campaign(n_per_f=5000, seed=3)
    el, az = r["m0_elevation_deg"].to_numpy(), r["m0_azimuth_deg"].to_numpy()
    rng = np.random.default_rng(4)
    # rate 24 % in the top elevation band, 3 % elsewhere: max/min of 8 expected on the 9 bands
    top = el > np.degrees(np.arcsin(7 / 9))
    anom = rng.random(len(r)) < np.where(top, 0.24, 0.03)
    cells = cell_ratios(az, el, anom)
    assert cells["grid"] == list(CELL_GRIDS[0])
    n_per_cell = len(r) / (12 * 9)
    # max/min of cells with ~ n_per_cell * rate anomalous each: the ends spread by a few s.e.
    se_min = np.sqrt(0.03 * n_per_cell) / (0.03 * n_per_cell)
    assert 8 / (1 + 4 * se_min) < cells["max_over_min"] < 8 / (1 - 4 * se_min) ** 2
    assert cells["p90_over_p10"] <= cells["max_over_min"]
    sparse = cell_ratios(az, el, rng.random(len(r)) < 0.001)  # ~ 40 anomalous rollers
    assert sparse["grid"] is None or sparse["fewest_anomalous"] >= TOLERANCES.min_anomalous_per_cell
    assert sparse["grid"] != list(CELL_GRIDS[0])
    none = cell_ratios(az, el, np.zeros(len(r), bool))
    assert none["grid"] is None and none["max_over_min"] is None


@pytest.mark.slow
def test_paper_campaign_meets_the_targets(tmp_path):
    from mqr_discover import PRESETS, generate, train_anomaly_model

    data = tmp_path / "paper"
    generate(data, PRESETS["paper"], seed=0)
    report = train_anomaly_model(data, seed=0)
    report.save(tmp_path / "anomaly")
    m = report.metrics
    assert m["n_train"] + m["n_test"] + m["straight"]["n_total"] == 100_000
    assert m["roc_auc"] >= 0.98
    assert m["average_precision"] >= 0.7
    share = {k: v["relative_to_largest"] for k, v in m["permutation_importance"].items()}
    assert share["psi_deg"] <= 0.10 and share["m0_azimuth_deg"] <= 0.10
    assert 1.5 <= m["partial_dependence"]["frequency_hz"]["argmax"] <= 2.0
    v = m["partial_dependence"]["v0_um_s"]
    p = np.asarray(v["p_anomalous_pct"])
    assert p[-5:].mean() > 3 * p[:5].mean()  # rises with v0
    assert np.corrcoef(v["grid"], p)[0, 1] > 0.8
    assert report.wall_time_s <= 60.0
    for name in ("model.skops", "metrics.json", "fig4.png", "paper_comparison.md"):
        assert (tmp_path / "anomaly" / name).is_file()
    written = json.loads((tmp_path / "anomaly" / "metrics.json").read_text())
    verdicts = written["paper_comparison"]
    assert verdicts["direction"]["verdict"].startswith("agrees: flat")
    assert verdicts["speed"]["verdict"].startswith("agrees: rises")


@pytest.fixture(scope="module")
def simulated() -> pd.DataFrame:
    """The rollers table of a small simulated campaign at the two peak frequencies."""
    from reference_model import CampaignDesign, rollers_frame, simulate

    ic = CampaignDesign(frequencies_hz=(1.5, 2.0), n_per_frequency=1500).sample(seed=5)
    return rollers_frame(simulate(ic))


def test_replanted_labels_of_a_simulated_campaign_flip_the_psi_and_overall_verdicts(simulated):
    c = compare(simulated)
    n_anom = c["overall"]["sim_n_anomalous"]
    assert n_anom >= 100  # enough anomalous rollers for the χ² test to have bins
    assert c["direction"]["verdict"].startswith("agrees: flat")
    # only the two peak frequencies: ≈ 7.5 % anomalous, far from the paper's 3.2 % overall
    assert c["overall"]["verdict"].startswith("far")
    # ψ: the same number of anomalous rollers, now the ones whose ψ is nearest 90°
    psi = simulated["psi_deg"].to_numpy()
    by_psi = np.argsort(np.abs(np.mod(psi - 90.0 + 180.0, 360.0) - 180.0), kind="stable")
    straight = simulated["label"].astype(str).to_numpy() == "straight"
    relabel = np.where(straight, "straight", "regular").astype(object)
    relabel[by_psi[:n_anom]] = "anomalous"
    c_psi = compare(simulated.assign(label=relabel))
    assert c_psi["direction"]["verdict"].startswith("differs")
    # overall: re-planted at random with the paper's 3.22 %, then with 10 %
    u = np.random.default_rng(0).random(len(simulated))
    for rate, verdict in ((0.0322, ("agrees", "close")), (0.10, ("far",))):
        planted = simulated.assign(label=np.where(u < rate, "anomalous", "regular"))
        assert (planted["label"] == "anomalous").any()
        assert compare(planted)["overall"]["verdict"].startswith(verdict), rate
