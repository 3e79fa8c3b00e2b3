"""From a microscope video to labels, as an experimenter would: a small synthetic video
(Gaussian spots on a Poisson + read-noise background) located and linked by real trackpy
(``tp.batch``, ``tp.link``), then ``tracks`` on its table with the camera's mirror (image rows
point down) and rotation against the coils unknown: ``--y-axis auto --field-phase-deg auto``.

The truth is planted: the rollers' initial conditions (their labels from the simulator), the
image's handedness, the field's phase at frame 0 and the camera's rotation against the coils.
The rotation and the phase are one unknown (the phase in the camera's frame is their sum),
which the model knows modulo 180°.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mqr_discover.tracks import InferSettings, TracksSettings, analyze_tracks, simulate_tracks
from reference_model import CampaignDesign, InitialConditions, simulate

trackpy = pytest.importorskip("trackpy")
# trackpy's own warnings about its pandas calls and empty search windows, by category
pytestmark = [
    pytest.mark.filterwarnings("ignore::UserWarning:trackpy.*"),
    pytest.mark.filterwarnings("ignore::DeprecationWarning:trackpy.*"),
    pytest.mark.filterwarnings("ignore::FutureWarning:trackpy.*"),
]

DT, PIXEL_UM, FREQUENCY = 0.04, 2.0, 1.5
N_FRAMES = 101  # 4 s
SIZE = 160  # pixels: 320 µm
FIELD_PHASE_DEG, CAMERA_ROTATION_DEG = 70.0, 25.0


def _rollers() -> InitialConditions:
    """Slow-ish rollers of the paper's distribution, so that they stay in a small field of view."""
    pool = CampaignDesign(frequencies_hz=(FREQUENCY,), n_per_frequency=40).sample(seed=27182)
    slow = np.flatnonzero(pool.v0_um_s < 45.0)[:6]
    return pool.take(slow)


def _render(table: pd.DataFrame, rng: np.random.Generator) -> np.ndarray:
    """Frames (N_FRAMES, SIZE, SIZE) of Gaussian spots (σ 1.5 px, 2000 photons above a
    background of 20) with Poisson shot noise and Gaussian read noise (3 counts)."""
    frames = np.full((N_FRAMES, SIZE, SIZE), 20.0)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    sigma, photons = 1.5, 2000.0
    for row in table.itertuples(index=False):
        x, y = row.x, row.y
        x0, y0 = int(x), int(y)
        sl = (slice(max(y0 - 6, 0), y0 + 7), slice(max(x0 - 6, 0), x0 + 7))
        spot = np.exp(-((xx[sl] - x) ** 2 + (yy[sl] - y) ** 2) / (2 * sigma**2))
        frames[int(row.frame)][sl] += photons / (2 * np.pi * sigma**2) * spot
    noisy = rng.poisson(frames) + rng.normal(0.0, 3.0, frames.shape)
    return np.clip(noisy, 0, 65535).astype(np.uint16)  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def video_tracks():
    initial = _rollers()
    rng = np.random.default_rng(314159)
    # positions in the coils' frame (field phase φ at frame 0), seen by a camera turned by α
    # against the coils, in image rows (y down)
    table = simulate_tracks(
        initial,
        frame_interval_s=DT,
        n_frames=N_FRAMES,
        noise_um=0.0,
        pixel_size_um=PIXEL_UM,
        seed=5,
        field_phase_deg=FIELD_PHASE_DEG,
        max_first_frame=0,
        y_axis="up",
    )
    c, s = np.cos(np.radians(-CAMERA_ROTATION_DEG)), np.sin(np.radians(-CAMERA_ROTATION_DEG))
    table["x"], table["y"] = c * table.x - s * table.y, -(s * table.x + c * table.y)
    # place the rollers inside the small field of view, apart from each other
    starts = {
        pid: (30 + 50 * (i % 3), 45 + 70 * (i // 3)) for i, pid in enumerate(initial.roller_id)
    }
    first = table.groupby("particle")[["x", "y"]].transform("first")
    table["x"] = table["x"] - first["x"] + table["particle"].map(lambda p: starts[p][0])
    table["y"] = table["y"] - first["y"] + table["particle"].map(lambda p: starts[p][1])
    table = table[(table.x > 8) & (table.x < SIZE - 8) & (table.y > 8) & (table.y < SIZE - 8)]
    frames = _render(table, rng)
    located = trackpy.batch(list(frames), diameter=9, minmass=500, processes=1)
    linked = trackpy.link(located, search_range=5, memory=3)
    return initial, table, linked


def test_trackpy_finds_every_roller(video_tracks):
    initial, _, linked = video_tracks
    lengths = linked.groupby("particle").size()
    assert (lengths >= 60).sum() == len(initial)
    assert set(linked.columns) >= {"frame", "particle", "x", "y", "ep"}


def test_labels_fits_and_the_phase_modulo_180_with_orientation_unknown(video_tracks):
    initial, planted, linked = video_tracks
    settings = TracksSettings(
        DT,
        PIXEL_UM,
        FREQUENCY,
        field_phase_deg="auto",
        y_axis="auto",
        infer=True,
        n_bootstrap=50,
        orientation_particles=3,
        fit=InferSettings(fit_window_s=2.0, n_starts=64),
    )
    result = analyze_tracks(linked, settings)
    o = result.orientation
    assert o.y_axis == "down" and o.y_axis_source == "fitted" and o.determined
    expected = (FIELD_PHASE_DEG + CAMERA_ROTATION_DEG) % 180.0
    error = (o.field_phase_deg - expected + 90.0) % 180.0 - 90.0
    assert abs(error) < max(4 * o.phase_err_deg, 2.0), (o.field_phase_deg, o.phase_err_deg)
    table = result.table
    long = table[table["n_frames"] >= 60]
    assert len(long) == len(initial)
    # which planted roller is which trackpy particle: the nearest start
    start = planted.groupby("particle")[["x", "y"]].first()
    first = (
        linked.sort_values("frame").groupby("particle")[["x", "y"]].first().loc[long["particle"]]
    )
    match = {
        int(p): int(start.index[np.argmin(np.hypot(*(start.to_numpy() - xy).T))])
        for p, xy in zip(first.index, first.to_numpy(), strict=True)
    }
    truth = pd.Series(simulate(initial).label_names, index=initial.roller_id)
    labels = long.set_index("particle")["label"]
    turning = [p for p in labels.index if truth[match[p]] != "straight"]
    assert all(labels[p] == truth[match[p]] for p in turning)
    assert long["converged"].mean() >= 0.8
    assert (long["predicted_label"] == long["label"]).all()
    # the moment's size is recovered (its sign goes with the phase's 180° choice)
    norm = pd.Series(np.linalg.norm(initial.m0_Am2, axis=1), index=initial.roller_id)
    fitted = long.set_index("particle")["m0_norm_Am2"]
    ok = long.set_index("particle")["converged"]
    errors = [abs(fitted[p] / norm[match[p]] - 1) for p in fitted.index if ok[p]]
    assert np.median(errors) < 0.05
