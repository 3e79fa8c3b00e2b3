"""The issue's "done when" on the paper campaign (100,000 rollers): slow, run with ``-m slow``."""

from __future__ import annotations

import numpy as np
import pytest

from mqr_discover import PRESETS, generate, train_anomaly_model


@pytest.mark.slow
def test_paper_campaign_meets_the_targets(tmp_path):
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
