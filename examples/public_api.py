"""A tour of the public Python API: everything the command line does, from Python.

Run ``python examples/public_api.py [WORKDIR]``. It simulates a small SINDy design in memory,
recovers the equations, saves the fit and loads it back, integrates the recovered equations
for a roller the fit never saw and compares with the reference simulator, then trains the
anomaly classifier on a small campaign, saves it, loads it and predicts on a DataFrame.
The test suite runs it (tests/test_api.py).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from mqr_discover import (
    PRESETS,
    AnomalySettings,
    fit_sindy,
    load_anomaly_model,
    load_sindy,
    predict_anomaly,
    simulate_campaign,
    train_anomaly_model,
)
from reference_model import (
    PAM2_PER_AM2,
    UM_PER_M,
    CampaignDesign,
    SimulationSettings,
    simulate_trajectories,
)


def sindy_tour(workdir: Path) -> float:
    """Fit, save, reload, and roll out a held-out roller; returns the relative error."""
    # The SINDy preset's design with fewer and shorter trajectories: 5 f x 3 B0 x 3 rollers, 1 s
    preset = PRESETS["sindy"].with_overrides(
        n_per_frequency=3, keep_per_frequency=3, duration_s=1.0
    )
    data = simulate_campaign(preset, seed=1)
    fit = fit_sindy(data, seed=0)
    print(fit.summary().splitlines()[0])
    fit.save(workdir / "sindy")
    model = load_sindy(workdir / "sindy")

    # A roller the fit never saw, simulated for 1 s by the reference model.
    roller = CampaignDesign(frequencies_hz=(1.2,), fields_mT=(9.0,), n_per_frequency=1).sample(99)
    settings = SimulationSettings(duration_s=1.0)
    ref = simulate_trajectories(roller, data.params, settings, trajectory_interval_s=0.005)
    scale = np.array([UM_PER_M, UM_PER_M, PAM2_PER_AM2, PAM2_PER_AM2, PAM2_PER_AM2])
    states = ref.data[0, :, 2:7] * scale  # vx vy [um/s], mx my mz [pAm2]
    predicted = model.simulate(states[0], ref.t_s, frequency_hz=1.2, field_mT=9.0)
    std = states.std(axis=0)
    error = float(np.linalg.norm((predicted - states) / std) / np.linalg.norm(states / std))
    print(f"held-out roller, 1 s: relative error of the recovered model {error:.2e}")
    return error


def anomaly_tour(workdir: Path) -> np.ndarray:
    """Train, save, reload and predict on a DataFrame; returns p_anomalous."""
    preset = PRESETS["quick"].with_overrides(frequencies_hz=(1.5, 2.0), n_per_frequency=1500)
    data = simulate_campaign(preset, seed=2)
    fit = train_anomaly_model(data, seed=0, settings=AnomalySettings(n_estimators=60))
    print(fit.summary().splitlines()[1])
    fit.save(workdir / "anomaly", figures=False)
    model = load_anomaly_model(workdir / "anomaly" / "model.skops")
    fresh = simulate_campaign(preset.with_overrides(n_per_frequency=50), seed=3).rollers
    # Any DataFrame with the initial-condition columns; rollers outside the ranges the model was
    # trained on are predicted too, with a UserWarning naming the column and the range.
    table = predict_anomaly(model, fresh)
    assert np.array_equal(table["p_anomalous"], model.predict_proba(fresh)[:, 1])
    print(table.head(3).to_string(index=False))
    return table["p_anomalous"].to_numpy()


def main(workdir: Path) -> None:
    sindy_tour(workdir)
    anomaly_tour(workdir)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp))
