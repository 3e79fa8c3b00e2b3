"""explain on the paper campaign and fresh 6 and 16 mT campaigns (the issue's "done when"):
slow, run with ``-m slow``."""

from __future__ import annotations

import pytest

from mqr_discover import PRESETS, generate
from mqr_discover.explanation import explain


@pytest.mark.slow
def test_groups_transfer_rule_and_onset_on_the_paper_campaign(tmp_path):
    paper = PRESETS["paper"]
    generate(tmp_path / "paper", paper, seed=0)
    for b0, seed in ((6.0, 11), (16.0, 12)):
        preset = paper.with_overrides(fields_mT=(b0,), n_per_frequency=5000, keep_per_frequency=0)
        generate(tmp_path / f"f{b0:g}", preset, seed=seed)
    result = explain([tmp_path / "paper", tmp_path / "f6", tmp_path / "f16"], seed=0)
    s = result.scores.set_index(["model", "evaluation"])
    for ev in ("f6 at 6 mT", "f16 at 16 mT"):
        groups = s.loc[("forest (groups)", ev)]
        assert groups["roc_auc"] >= 0.98 and groups["average_precision"] >= 0.8
        assert ("forest (raw)", ev) in s.index
    held = "held-out (paper)"
    assert result.rule.n_conditions_ <= 3
    assert (
        s.loc[("rule (groups)", held), "roc_auc"]
        >= 0.95 * s.loc[("forest (groups)", held), "roc_auc"]
    )
    t = result.threshold
    assert t.low <= t.value <= t.high
    # Π_ω* measured on the training split holds out of sample: anomalous rollers below it are rare.
    b = result.below
    assert (b["n_anomalous_below"] <= 0.01 * b["n_anomalous"]).all()
    assert result.collapse.spread.dispersion < result.collapse.spread_moment.dispersion
