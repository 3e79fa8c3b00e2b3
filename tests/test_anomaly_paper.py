"""The paper comparison: every verdict is a status that follows from the numbers.

Synthetic rollers tables with planted label probabilities: each statement is checked on a plant
that should keep its status and on one that should change it, and the two readings of Fig. 4
(counts, as the figure draws them, and rates) are checked where the sampling makes them differ.
The paper-campaign check at the end is slow (run with ``-m slow``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib import resources

import numpy as np
import pandas as pd
import pytest

from mqr_discover.anomaly import across_models, compare, load_paper_reported
from mqr_discover.anomaly._numbers import cell_ratios
from mqr_discover.anomaly._report import comparison_json, comparison_markdown
from mqr_discover.anomaly._settings import CELL_GRIDS, TOLERANCES
from mqr_discover.anomaly._verdicts import Part, Verdict, worst

FREQS = (0.2, 0.46, 0.86, 1.0, 1.5, 2.0, 2.5, 2.75)
#: Paper-like rates per frequency: peak ≈ 10 % at 1.5 Hz, overall ≈ 3.2 %.
RATE_BY_F = {
    0.2: 0.005,
    0.46: 0.01,
    0.86: 0.02,
    1.0: 0.03,
    1.5: 0.10,
    2.0: 0.05,
    2.5: 0.03,
    2.75: 0.01,
}
ELEVATION_FOLD = 8.0


def _campaign(
    n_per_f: int = 5000, seed: int = 0, orientation: str = "sphere", log_moment: bool = False
) -> pd.DataFrame:
    """Initial conditions drawn as a campaign draws them (labels to be planted)."""
    rng = np.random.default_rng(seed)
    n = n_per_f * len(FREQS)
    if orientation == "sphere":
        sin_el = rng.uniform(-1.0, 1.0, n)
    else:
        sin_el = np.sin(np.radians(rng.uniform(-90.0, 90.0, n)))
    lo, hi = 0.3, 30.0
    norm = np.exp(rng.uniform(np.log(lo), np.log(hi), n)) if log_moment else rng.uniform(lo, hi, n)
    return pd.DataFrame(
        {
            "roller_id": np.arange(n),
            "frequency_hz": np.repeat(FREQS, n_per_f),
            "field_mT": 11.2,
            "m0_norm_Am2": norm * 1e-12,
            "m0_elevation_deg": np.degrees(np.arcsin(sin_el)),
            "m0_azimuth_deg": rng.uniform(-180.0, 180.0, n),
            "v0_um_s": rng.uniform(20.0, 200.0, n),
            "psi_deg": rng.uniform(0.0, 360.0, n),
        }
    )


def _paper_like(r: pd.DataFrame, fold: float = ELEVATION_FOLD) -> np.ndarray:
    """Anomalous probability with the paper's statements built in (mean 1 in each factor)."""
    base = r["frequency_hz"].map(RATE_BY_F).to_numpy()
    speed = 2 * (r["v0_um_s"].to_numpy() - 20.0) / 180.0
    high = np.abs(r["m0_elevation_deg"].to_numpy()) > 45
    elevation = np.where(high, fold, 1.0) / (high.mean() * fold + 1 - high.mean())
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
    """Orientations drawn uniformly in angle: there counts and rates read the same."""
    return _campaign(n_per_f=20_000, orientation="angles")


@pytest.fixture(scope="module")
def baseline(campaign):
    return compare(_plant(campaign, _paper_like(campaign)))


def _replanted(campaign: pd.DataFrame, change: Callable[[pd.DataFrame], np.ndarray]):
    return compare(_plant(campaign, np.clip(_paper_like(campaign) * change(campaign), 0, 1)))


def _part(c, key: str, name: str) -> Part:
    (part,) = [p for p in c[key].verdict.parts if p.name == name]
    return part


def test_paper_figures_come_from_the_data_file():
    paper = load_paper_reported()
    assert (paper.n_anomalous, paper.n_simulated) == (3220, 100_000)
    assert paper.peak_frequency_hz == 1.5 and paper.peak_n_anomalous / paper.peak_n_simulated == 0.1
    assert paper.elevation_fold_range == (5.0, 20.0) and paper.elevation_threshold_deg == 45.0
    assert paper.moment_range_pAm2 == pytest.approx((1.0, 30.0))
    assert (paper.speed_trend, paper.direction_trend) == ("rises", "flat")
    assert all(paper.sources[k] for k in ("overall", "peak", "elevation", "moment"))


def test_a_row_has_the_worst_status_of_its_parts():
    assert worst(["agrees", "close"]) == "close"
    assert worst(["close", "partly", "agrees"]) == "partly"
    assert worst(["agrees", "differs", "no-statement"]) == "differs"
    assert worst(["no-statement"]) == "no-statement"
    v = Verdict.of(Part("a", "agrees", "x"), Part("b", "close", "y"))
    assert v.status == "close" and v.reason == "x; y"


def test_the_paper_like_plant_agrees_with_every_statement(baseline):
    status = {s.key: s.status for s in baseline.statements}
    assert status["overall"] in ("agrees", "close")
    assert status["peak"] == "agrees"
    assert status["all_frequencies"] == "agrees"
    # the map's max/min is an extreme of noisy cells: the planted 8× reads 8× or more
    assert status["elevation"] in ("agrees", "close")
    assert _part(baseline, "elevation", "increase").status == "agrees"
    assert status["speed"] == status["direction"] == "agrees"
    assert status["azimuth"] == status["relative_azimuth"] == "no-statement"
    assert status["moment"] == "agrees"
    # angles drawn uniformly: the counts in the map are rates, both readings agree
    assert not any(s.readings_differ for s in baseline.statements)


def test_overall_rate_planted_at_ten_percent_differs(campaign):
    c = compare(_plant(campaign, np.full(len(campaign), 0.10)))
    assert c["overall"].status == "differs"
    assert c["overall"].numbers["pct"] == pytest.approx(10 * 0.98, abs=0.5)


def test_overall_rate_within_a_quarter_but_beyond_noise_is_close(campaign):
    c = compare(_plant(campaign, np.full(len(campaign), 0.0322 * 1.15 / 0.98)))
    assert c["overall"].status == "close"
    assert abs(c["overall"].numbers["z_vs_paper"]) > TOLERANCES.z_noise


def test_labels_that_depend_on_psi_are_not_flat(campaign):
    c = _replanted(campaign, lambda r: 1 + 0.9 * np.cos(np.radians(r["psi_deg"].to_numpy())))
    assert c["direction"].status == "differs"
    assert c["direction"].numbers["counts"]["p_value"] < TOLERANCES.alpha_flat
    # the other angle statements are untouched by a plant in ψ alone
    assert c["azimuth"].numbers["counts"]["p_value"] >= TOLERANCES.alpha_flat


def test_labels_that_depend_on_the_azimuth_are_not_flat(campaign):
    c = _replanted(campaign, lambda r: 1 + 0.9 * np.sin(np.radians(r["m0_azimuth_deg"].to_numpy())))
    assert c["azimuth"].numbers["counts"]["p_value"] < TOLERANCES.alpha_flat
    assert c["azimuth"].status == "no-statement"


def test_a_peak_moved_to_two_hertz_differs(campaign):
    f = campaign["frequency_hz"].to_numpy()
    swap = np.where(f == 1.5, 0.5, np.where(f == 2.0, 2.0, 1.0))  # 1.5 Hz 5 %, 2 Hz 10 %
    c = _replanted(campaign, lambda r: swap)
    assert c["peak"].numbers["counts"]["peak_hz"] == 2.0
    assert c["peak"].status == "differs"
    assert _part(c, "peak", "location").status == "differs"


def _exact_counts(r: pd.DataFrame, counts: dict[float, int]) -> pd.DataFrame:
    """Labels with exactly ``counts[f]`` anomalous rollers at frequency f (the first ones drawn:
    the rows are independent draws, so these are a random subset)."""
    f = r["frequency_hz"].to_numpy()
    rank = r.groupby("frequency_hz").cumcount().to_numpy()
    k = np.array([counts[v] for v in f])
    return r.assign(label=np.where(rank < k, "anomalous", "regular").astype(object))


def test_a_peak_beside_the_papers_with_a_low_rate_is_close_never_agrees():
    """The default model's case: most anomalous at 2 Hz (8.19 %), 1.5 Hz at 7.13 %, within
    sampling noise of it, and the peak rate 18 % below the paper's 10 %."""
    r = _campaign(n_per_f=10_000, seed=4)
    counts = {f: int(10_000 * rate) for f, rate in RATE_BY_F.items()} | {1.5: 713, 2.0: 819}
    c = compare(_exact_counts(r, counts))
    assert c["peak"].numbers["counts"]["peak_hz"] == 2.0
    assert abs(c["peak"].numbers["counts"]["z_vs_paper_peak_hz"]) < TOLERANCES.z_noise
    assert _part(c, "peak", "location").status == "close"
    assert _part(c, "peak", "rate").status == "close"
    assert c["peak"].status == "close"
    counts |= {1.5: 600}  # now 2 Hz is above 1.5 Hz by more than the noise
    assert compare(_exact_counts(r, counts))["peak"].status == "differs"
    counts |= {1.5: 1000, 2.0: 700}  # the paper's own peak
    assert compare(_exact_counts(r, counts))["peak"].status == "agrees"


def test_a_frequency_without_anomalies_differs(campaign):
    c = _replanted(campaign, lambda r: (r["frequency_hz"].to_numpy() != 0.2).astype(float))
    assert c["all_frequencies"].status == "differs"
    (none,) = c["all_frequencies"].numbers["without_anomalous"]
    # the Wilson upper bound of 0 in n: about 3.84 / n at 95 %
    assert none["pct_high"] == pytest.approx(100 * 3.84 / none["n"], rel=0.01)


def test_a_campaign_over_part_of_the_frequencies_is_partly(campaign):
    part = campaign[campaign["frequency_hz"].isin((1.5, 2.0))]
    c = compare(_plant(part, _paper_like(part)))
    assert c["all_frequencies"].status == "partly"


def test_no_elevation_effect_differs_under_both_readings(campaign):
    c = _replanted(campaign, lambda r: 1 / _paper_like_elevation(r))
    e = c["elevation"]
    assert e.status == e.other.status == "differs"
    low, high = e.numbers["rates"]["ratio_interval"]
    assert low < 1 < high


def _paper_like_elevation(r: pd.DataFrame) -> np.ndarray:
    high = np.abs(r["m0_elevation_deg"].to_numpy()) > 45
    return np.where(high, ELEVATION_FOLD, 1.0) / (high.mean() * ELEVATION_FOLD + 1 - high.mean())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_on_the_sphere_a_higher_polar_rate_is_fewer_polar_counts(seed):
    """Issue 19: drawn uniformly on the sphere, |el| > 45° holds 29 % of the rollers; a rate
    1.8× higher there is 0.75× the counts per degree below 45°: the rate reading agrees that it
    is likelier, the counts (what Fig. 4(d) draws) say the opposite."""
    r = _campaign(n_per_f=10_000, seed=10 + seed, orientation="sphere")
    c = compare(_plant(r, _paper_like(r, fold=1.8), seed=seed))
    e = c["elevation"]
    assert e.reading == "counts" and e.readings_differ
    share = 1 - np.sqrt(0.5)
    counts, rates = e.numbers["counts"], e.numbers["rates"]
    assert rates["ratio"] == pytest.approx(1.8, rel=0.15)
    assert counts["ratio"] == pytest.approx(1.8 * share / (1 - share), rel=0.15)
    assert _part(c, "elevation", "increase").status == "differs"
    assert [p.status for p in e.other.parts if p.name == "increase"] == ["agrees"]


def test_a_flat_speed_dependence_differs(campaign):
    speed = 2 * (campaign["v0_um_s"].to_numpy() - 20.0) / 180.0
    c = _replanted(campaign, lambda r: 1 / np.maximum(speed, 1e-3))
    assert c["speed"].status == "differs"
    assert abs(c["speed"].numbers["counts"]["z"]) <= TOLERANCES.z_noise  # flat, not falling


def test_anomalies_confined_to_small_moments_are_narrower(campaign):
    small = campaign["m0_norm_Am2"].to_numpy() < 8e-12
    c = _replanted(campaign, lambda r: small.astype(float))
    # the upper end (below 8) misses the paper's 30 by more than the factor 2; the lower one
    # (0.3 + 5 % of 7.7 ≈ 0.7) is within a factor 2 of its 1: one end of two holds
    assert c["moment"].numbers["counts"]["high_pAm2"] < 8.0
    assert 0.5 < c["moment"].numbers["counts"]["low_pAm2"] < 2.0
    assert c["moment"].status == "partly"


def test_log_uniform_moments_count_lower_than_their_rates():
    """Drawn log-uniformly, small moments are many: the anomalous counts sit lower in |m0|
    than the rate, which a uniform campaign would count."""
    r = _campaign(n_per_f=10_000, seed=5, log_moment=True)
    small = r["m0_norm_Am2"].to_numpy() < 12e-12
    c = compare(_plant(r, np.where(small, 0.05, 0.0)))
    m = c["moment"].numbers
    # the rate is flat below 12: read as rates, 5–95 % of [0.3, 12] ≈ 0.9–11.4; counted, a
    # log-uniform 5–95 % of [0.3, 12] ≈ 0.36–10
    assert m["rates"]["low_pAm2"] == pytest.approx(0.3 + 0.05 * 11.7, rel=0.15)
    assert m["rates"]["high_pAm2"] == pytest.approx(0.3 + 0.95 * 11.7, rel=0.08)
    assert m["counts"]["low_pAm2"] == pytest.approx(0.3 * 40**0.05, rel=0.1)
    assert m["counts"]["high_pAm2"] == pytest.approx(0.3 * 40**0.95, rel=0.08)


def test_a_dependence_on_the_relative_azimuth_is_reported(campaign):
    rel = np.cos(np.radians(campaign["m0_azimuth_deg"] - campaign["psi_deg"])).to_numpy()
    c = _replanted(campaign, lambda r: 0.2 + 1.6 * rel**2)
    assert c["relative_azimuth"].numbers["z"] > TOLERANCES.z_noise
    assert c["relative_azimuth"].status == "no-statement"
    assert c["direction"].status == "agrees"  # ψ's marginal stays flat


def test_other_paper_figures_change_the_verdict(campaign, baseline, tmp_path):
    """The verdict follows the data file: a paper that reported 10 % overall is far from 3 %."""
    packaged = resources.files("mqr_discover") / "data" / "paper_reported.json"
    raw = json.loads(packaged.read_text("utf-8"))
    raw["overall"]["n_anomalous"] = 10_000
    path = tmp_path / "paper.json"
    path.write_text(json.dumps(raw))
    other = load_paper_reported(path)
    c = compare(_plant(campaign, _paper_like(campaign)), paper=other)
    assert c["overall"].status == "differs"
    assert "10,000 anomalous of 100,000" in comparison_markdown(
        [c], paper=other, tolerances=TOLERANCES
    )


def test_the_report_and_the_json_carry_the_computed_statuses(baseline):
    paper = load_paper_reported()
    sphere = _campaign(n_per_f=5000, seed=8, orientation="sphere")
    other = compare(_plant(sphere, _paper_like(sphere, fold=1.8)), name="sphere plant")
    text = comparison_markdown([baseline, other], paper=paper, tolerances=TOLERANCES)
    for s in baseline.statements:
        assert s.verdict.reason.replace("|", r"\|") in text
    assert f"|z| within sampling noise: {TOLERANCES.z_noise:g}" in text
    assert "Wilson" in text and "Katz" in text and "DESIGN" not in text
    entries = comparison_json([baseline, other])
    assert len(entries) == 2 * len(baseline.statements)
    assert {"model", "statement", "status", "reason", "reading", "numbers"} <= set(entries[0])
    json.dumps(entries, allow_nan=False, default=float)  # strict JSON once written
    a = across_models([baseline, other])
    assert a["statements"]["elevation"]["sphere plant"] == other["elevation"].status
    assert "## Across the models" in text


def test_cell_ratios_recover_a_planted_contrast_and_never_divide_by_zero():
    r = _campaign(n_per_f=10_000, seed=3)  # ~ 22 anomalous expected in the sparsest cell
    el, az = r["m0_elevation_deg"].to_numpy(), r["m0_azimuth_deg"].to_numpy()
    rng = np.random.default_rng(4)
    # rate 24 % in the top equal-area elevation band, 3 % elsewhere: max/min of 8 expected
    top = el > np.degrees(np.arcsin(7 / 9))
    anom = rng.random(len(r)) < np.where(top, 0.24, 0.03)
    cells = cell_ratios(az, el, anom, TOLERANCES)
    assert cells["grid"] == list(CELL_GRIDS[0])
    n_per_cell = len(r) / (12 * 9)
    # max/min of cells with ~ n_per_cell * rate anomalous each: the ends spread by a few s.e.
    se_min = np.sqrt(0.03 * n_per_cell) / (0.03 * n_per_cell)
    assert 8 / (1 + 4 * se_min) < cells["max_over_min"] < 8 / (1 - 4 * se_min) ** 2
    assert cells["p90_over_p10"] <= cells["max_over_min"]
    low, high = cells["max_over_min_interval"]
    assert low < cells["max_over_min"] < high
    sparse = cell_ratios(az, el, rng.random(len(r)) < 0.001, TOLERANCES)  # ~ 40 anomalous
    assert sparse["grid"] is None or sparse["fewest_anomalous"] >= TOLERANCES.min_anomalous_per_cell
    assert sparse["grid"] != list(CELL_GRIDS[0])
    none = cell_ratios(az, el, np.zeros(len(r), bool), TOLERANCES)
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
    for name in (
        "model.skops",
        "metrics.json",
        "fig4.png",
        "paper_comparison.md",
        "paper_comparison.json",
    ):
        assert (tmp_path / "anomaly" / name).is_file()
    entries = json.loads((tmp_path / "anomaly" / "paper_comparison.json").read_text())
    status = {e["statement"]: e["status"] for e in entries}
    assert status["direction"] == status["speed"] == "agrees"
    assert status["peak"] != "agrees"  # 2 Hz against the paper's 1.5 Hz, 18 % low


@pytest.fixture(scope="module")
def simulated() -> pd.DataFrame:
    """The rollers table of a small simulated campaign at the two peak frequencies."""
    from reference_model import CampaignDesign, rollers_frame, simulate

    ic = CampaignDesign(frequencies_hz=(1.5, 2.0), n_per_frequency=1500).sample(seed=5)
    return rollers_frame(simulate(ic))


def test_replanted_labels_of_a_simulated_campaign_change_the_psi_and_overall_status(simulated):
    c = compare(simulated)
    n_anom = c["overall"].numbers["n_anomalous"]
    assert n_anom >= 100  # enough anomalous rollers for the χ² test to have bins
    assert c["direction"].status == "agrees"
    # only the two peak frequencies: ≈ 7.5 % anomalous, far from the paper's 3.2 % overall
    assert c["overall"].status == "differs"
    # ψ: the same number of anomalous rollers, now the ones whose ψ is nearest 90°
    psi = simulated["psi_deg"].to_numpy()
    by_psi = np.argsort(np.abs(np.mod(psi - 90.0 + 180.0, 360.0) - 180.0), kind="stable")
    straight = simulated["label"].astype(str).to_numpy() == "straight"
    relabel = np.where(straight, "straight", "regular").astype(object)
    relabel[by_psi[:n_anom]] = "anomalous"
    assert compare(simulated.assign(label=relabel))["direction"].status == "differs"
    # overall: re-planted at random with the paper's 3.22 %, then with 10 %
    u = np.random.default_rng(0).random(len(simulated))
    for rate, statuses in ((0.0322, ("agrees", "close")), (0.10, ("differs",))):
        planted = simulated.assign(label=np.where(u < rate, "anomalous", "regular"))
        assert (planted["label"] == "anomalous").any()
        assert compare(planted)["overall"].status in statuses, rate
