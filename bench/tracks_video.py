"""From microscope movies to calibrated mobilities, as an experimenter would, on movies that no
test uses: rendered, located and linked by real trackpy, then the documented three commands.

    python bench/tracks_video.py                          # 4 movies x 56 rollers, 10 s at 30 fps
    python bench/tracks_video.py --n-per-movie 20 --frames 180    # a quicker look
    python bench/tracks_video.py --calibrate-only DIR     # step 2 again on a run kept with --out
    python bench/tracks_video.py --from-calibration FILE  # step 3 alone, with a kept calibration

The movies (1.0, 1.5, 2.0 and 2.5 Hz at 11.2 mT): 30 frames/s, 1024 x 800 pixels of 2 µm,
Gaussian spots on an unevenly lit background with Poisson and read noise, the camera turned by
an odd angle against the coils with image rows pointing down, a different field phase at frame
0 in every movie; 40 % of the rollers blink out for 1-3 frames and 12 % for 5-9 (longer than
trackpy's memory, so those split into two particles). The rollers are the paper campaign's
distribution (slow enough to stay in view) with unequal mobilities, μ_⊥/μ_r = 2.7 and
μ̃_t/μ_r = 0.625 (μ_r = 5e13), integrated by the paper's rotate–project scheme at 0.1 ms (the
fits use RK4). trackpy: ``tp.batch`` then ``tp.link`` with memory 3; its table as it is (its
negative ``ep`` included).

The flow, from the default (equal) mobilities, orientation and phase unknown:

1. ``tracks --infer --y-axis auto --field-phase-deg auto`` on each movie's table;
2. ``calibrate --tracks`` on the four;
3. ``tracks --infer --y-axis auto --field-phase-deg auto --parameters calibration.json``.

Prints the ratios against the truth with their intervals, the labels against the truth (the
true state's θ̄ over each particle's frames), the converged fraction (also apart for the
particles whose every frame is nearest their roller, and for those into which trackpy linked
frames of another roller), the median errors of μ_r ‖m0‖ and of the elevation (each particle
against its roller at its first frame), and the wall time of each step.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from mqr_discover._inputs import read_parameters
from mqr_discover.tracks import (
    TracksCalibrationSettings,
    TracksSettings,
    analyze_tracks,
    calibrate_from_tracks,
)
from mqr_discover.tracks._calibrate_result import (
    read_calibrated_orientations,
    read_ratio_covariance,
)
from reference_model import (
    UM_PER_M,
    CampaignDesign,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)

TRUTH = RollerParameters(mu_r=5e13, mu_perp=2.7 * 5e13, mu_t=0.625 * 5e13)
FREQUENCIES = (1.0, 1.5, 2.0, 2.5)
FPS, PIXEL_UM, WIDTH, HEIGHT = 30.0, 2.0, 1024, 800
CAMERA_DEG = 23.0
PHASES = {1.0: 70.0, 1.5: 200.0, 2.0: 315.0, 2.5: 20.0}
SIGMA_PX, PHOTONS, BACKGROUND, READ = 1.6, 2500.0, 40.0, 3.0
# the lighting's bright spot, over the background: trackpy's per-frame background then exceeds
# the dim corners' local signal, and it returns negative ep there (tens per movie)
LIGHT = 4.0


def _movie(frequency: float, n: int, n_frames: int, seed: int) -> tuple[np.ndarray, pd.DataFrame]:
    """Frames (uint16) and the truth per roller and frame (position in pixels, moment)."""
    rng = np.random.default_rng(seed)
    pool = CampaignDesign(frequencies_hz=(frequency,), n_per_frequency=8 * n).sample(seed)
    initial = pool.take(np.flatnonzero(pool.v0_um_s < 90.0)[:n])
    dt = 1.0 / FPS
    # the paper's integrator at 0.1 ms, recording at the frames
    step = dt / round(dt / 1e-4)
    settings = SimulationSettings(
        scheme="paper", dt_s=step, duration_s=(n_frames - 1) * dt, sample_interval_s=dt
    )
    traj = simulate_trajectories(initial, TRUTH, settings, trajectory_interval_s=dt)
    phase = np.radians(PHASES[frequency] + CAMERA_DEG)
    c, s = np.cos(-phase), np.sin(-phase)  # the coils' frame seen by the turned camera
    xy = traj.position_m * UM_PER_M
    x = c * xy[..., 0] - s * xy[..., 1]
    y = s * xy[..., 0] + c * xy[..., 1]
    start = np.column_stack((rng.uniform(60, WIDTH - 60, n), rng.uniform(60, HEIGHT - 60, n)))
    col = start[:, 0:1] + x / PIXEL_UM
    row = start[:, 1:2] - y / PIXEL_UM  # image rows point down
    visible = np.ones((n, n_frames), dtype=bool)
    for i in range(n):
        u = rng.random()
        if u < 0.40:
            k, length = int(rng.integers(10, n_frames - 12)), int(rng.integers(1, 4))
        elif u < 0.52:
            k, length = int(rng.integers(10, n_frames - 12)), int(rng.integers(5, 10))
        else:
            continue
        visible[i, k : k + length] = False
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
    light = BACKGROUND * (1.0 + LIGHT * np.exp(-((xx - 300) ** 2 + (yy - 250) ** 2) / 4e5))
    frames = np.empty((n_frames, HEIGHT, WIDTH), dtype=np.uint16)
    half = 7
    for f in range(n_frames):
        image = light.copy()
        for i in np.flatnonzero(visible[:, f]):
            cx, cy = col[i, f], row[i, f]
            x0, y0 = int(cx), int(cy)
            if not (half <= x0 < WIDTH - half and half <= y0 < HEIGHT - half):
                continue
            sl = (slice(y0 - half, y0 + half + 1), slice(x0 - half, x0 + half + 1))
            spot = np.exp(-((xx[sl] - cx) ** 2 + (yy[sl] - cy) ** 2) / (2 * SIGMA_PX**2))
            image[sl] += PHOTONS / (2 * np.pi * SIGMA_PX**2) * spot
        noisy = rng.poisson(image) + rng.normal(0.0, READ, image.shape)
        frames[f] = np.clip(noisy, 0, 65535).astype(np.uint16)
    truth = pd.DataFrame(
        {
            "roller": np.repeat(initial.roller_id, n_frames),
            "frame": np.tile(np.arange(n_frames), n),
            "col": col.ravel(),
            "row": row.ravel(),
            "mx": traj.data[..., 4].ravel(),
            "my": traj.data[..., 5].ravel(),
            "mz": traj.data[..., 6].ravel(),
            "vx": traj.data[..., 2].ravel(),
            "vy": traj.data[..., 3].ravel(),
        }
    )
    return frames, truth


def _link(frames: np.ndarray) -> pd.DataFrame:
    import trackpy as tp

    tp.quiet()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=FutureWarning)
        warnings.simplefilter("ignore", category=UserWarning)
        spots = tp.batch(list(frames), diameter=9, minmass=500, processes=1)
        return tp.link(spots, search_range=6, memory=3)


def _match(table: pd.DataFrame, linked: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """Each analysed particle's roller (nearest at its first frame), the truth there, and the
    link's purity: the fraction of its analysed frames at which that roller is the nearest
    (below 1, trackpy linked frames of another roller into the part analysed)."""
    first = linked.sort_values("frame").groupby("particle").head(1).set_index("particle")
    rows = []
    by_frame = dict(tuple(truth.groupby("frame")))
    nearest = {}
    analysed = table.set_index("particle")
    for pid, g in linked.groupby("particle"):
        if pid not in analysed.index:
            continue
        start = int(analysed.loc[pid, "first_frame"])
        end = start + round(float(analysed.loc[pid, "duration_s"]) * FPS)
        g = g[(g["frame"] >= start) & (g["frame"] <= end)]
        ids = []
        for frame, x, y in zip(g["frame"], g["x"], g["y"], strict=True):
            c = by_frame[int(frame)]
            ids.append(int(c["roller"].iloc[int(np.argmin(np.hypot(c["col"] - x, c["row"] - y)))]))
        nearest[pid] = np.array(ids)
    for pid, r in table.set_index("particle").iterrows():
        f = int(r["first_frame"])
        candidates = by_frame[f]
        p = first.loc[pid]
        d = np.hypot(candidates["col"] - p["x"], candidates["row"] - p["y"])
        k = int(np.argmin(d.to_numpy()))
        t = candidates.iloc[k]
        roller = int(t["roller"])
        track = truth[
            (truth.roller == roller)
            & (truth.frame >= f)
            & (truth.frame < f + int(r["duration_s"] * FPS) + 1)
        ]
        vx, vy = track["vx"].to_numpy(), track["vy"].to_numpy()
        turn = np.angle((vx[1:] + 1j * vy[1:]) / (vx[:-1] + 1j * vy[:-1]))
        theta = np.degrees(turn.sum()) * 0.01 / max(r["duration_s"], 1e-9)
        label = "anomalous" if theta > 0.01 else "regular" if theta < -0.01 else "straight"
        m = np.array([t["mx"], t["my"], t["mz"]])
        rows.append(
            {
                "particle": pid,
                "distance_px": float(d.iloc[k]),
                "purity": float(np.mean(nearest[pid] == roller)),
                "true_label": label,
                "true_turning_deg": float(theta),
                "true_norm": float(np.linalg.norm(m)),
                "true_elevation": float(np.degrees(np.arcsin(m[2] / np.linalg.norm(m)))),
            }
        )
    return pd.DataFrame(rows).set_index("particle")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-per-movie", type=int, default=56)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--seed", type=int, default=777001)
    parser.add_argument("--out", help="keep the directories here (default: a temporary one)")
    parser.add_argument(
        "--calibrate-only",
        metavar="DIR",
        help="only step 2, on the step-1 outputs an earlier run kept in DIR (its --out)",
    )
    parser.add_argument(
        "--from-calibration",
        metavar="FILE",
        help="only step 3 (after tracking the same movies), with the calibration.json of a run "
        "kept with --out and the same arguments",
    )
    parser.add_argument(
        "--track-only",
        action="store_true",
        help="only render and track the movies (kept with --out)",
    )
    args = parser.parse_args()
    if args.calibrate_only:
        step2([Path(args.calibrate_only) / f"default-{f:g}" for f in FREQUENCIES], args.seed)
        return
    root = Path(args.out or tempfile.mkdtemp(prefix="tracks-video-"))
    root.mkdir(parents=True, exist_ok=True)
    tables, truths = {}, {}
    t0 = time.perf_counter()
    for k, f in enumerate(FREQUENCIES):
        # kept beside the outputs: a rerun with the same --out and arguments tracks nothing
        kept = root / f"linked-{f:g}-{args.n_per_movie}-{args.frames}-{args.seed}.parquet"
        if kept.exists():
            tables[f] = pd.read_parquet(kept)
            truths[f] = pd.read_parquet(kept.with_name("truth-" + kept.name))
        else:
            frames, truth = _movie(f, args.n_per_movie, args.frames, args.seed + k)
            tables[f] = _link(frames)
            truths[f] = truth
            tables[f].to_parquet(kept)
            truth.to_parquet(kept.with_name("truth-" + kept.name))
        neg = int((tables[f]["ep"] < 0).sum())
        print(
            f"{f:g} Hz: {tables[f]['particle'].nunique()} particles linked, {neg} negative ep",
            flush=True,
        )
    print(f"movies rendered and tracked in {time.perf_counter() - t0:.0f} s")
    if args.track_only:
        return

    def run(
        params: RollerParameters, tag: str, covariance=None, calibrated=()
    ) -> tuple[list[Path], pd.DataFrame, float]:  # type: ignore[no-untyped-def]
        start = time.perf_counter()
        dirs, parts = [], []
        for f, table in tables.items():
            settings = TracksSettings(
                1.0 / FPS,
                PIXEL_UM,
                f,
                field_mT=11.2,
                y_axis="auto",
                field_phase_deg="auto",
                infer=True,
                n_bootstrap=200,
                seed=args.seed,
                ratio_covariance=covariance,
                calibrated=calibrated,
            )
            result = analyze_tracks(table, settings, params)
            out = root / f"{tag}-{f:g}"
            result.save(out, force=True)
            dirs.append(out)
            matched = _match(result.table, table, truths[f])
            parts.append(result.table.set_index("particle").join(matched).assign(frequency=f))
            o = result.orientation
            print(
                f"  {tag} {f:g} Hz: y axis {o.y_axis}, phase {o.field_phase_deg:.4g} "
                f"(camera + field {(PHASES[f] + CAMERA_DEG) % 180:.4g} mod 180); "
                f"converged {int(result.table['converged'].sum())}/{len(result.table)}; "
                f"warnings: {len(result.warnings)}",
                flush=True,
            )
        return dirs, pd.concat(parts), time.perf_counter() - start

    if args.from_calibration:
        path = Path(args.from_calibration)
        _, after, t3 = run(
            read_parameters(path),
            "calibrated",
            read_ratio_covariance(path),
            read_calibrated_orientations(path),
        )
        report("3. tracks, calibrated", after, t3)
        return
    dirs, before, t1 = run(RollerParameters(), "default")
    report("1. tracks, default mobilities", before, t1)
    path, t2 = step2(dirs, args.seed)
    _, after, t3 = run(
        read_parameters(path),
        "calibrated",
        read_ratio_covariance(path),
        read_calibrated_orientations(path),
    )
    report("3. tracks, calibrated", after, t3)
    print(f"whole flow: {t1 + t2 + t3:.0f} s for {len(after)} particles; outputs in {root}")


def step2(dirs: list[Path], seed: int) -> tuple[Path, float]:
    """``calibrate --tracks`` on the four recordings; prints the ratios against the truth."""
    start = time.perf_counter()
    cal = calibrate_from_tracks(
        dirs, TracksCalibrationSettings(seed=seed), progress=lambda m: print("   ", m, flush=True)
    )
    t2 = time.perf_counter() - start
    cal_dir = dirs[0].parent / "calibration"
    cal.save(cal_dir, force=True)
    print(cal.summary())
    truth = {"mu_perp/mu_r": TRUTH.mu_perp / TRUTH.mu_r, "mu_t/mu_r": TRUTH.mu_t / TRUTH.mu_r}
    for r in cal.ratios:
        print(
            f"  {r.name}: {r.value:.4g} vs {truth[r.name]:.4g} ({100 * (r.value / truth[r.name] - 1):+.2f} %), "
            f"interval [{r.low:.4g}, {r.high:.4g}] covers: {r.low <= truth[r.name] <= r.high}"
        )
    print(f"2. calibrate --tracks: {t2:.0f} s")
    return cal_dir / "calibration.json", t2


def report(what: str, t: pd.DataFrame, seconds: float) -> None:
    ok = t["converged"].to_numpy(bool)
    label = (t["label"] == t["true_label"]).to_numpy(bool)
    norm_err = np.abs(t["m0_norm_Am2"] / t["true_norm"] - 1.0)
    # the phase is known modulo 180 deg: the elevation's sign goes with the branch
    elev_err = np.minimum(
        np.abs(t["m0_elevation_deg"] - t["true_elevation"]),
        np.abs(t["m0_elevation_deg"] + t["true_elevation"]),
    )
    z_norm = np.abs(t["m0_norm_Am2"] - t["true_norm"]) / t["m0_norm_err_Am2"]
    z_elev = elev_err / t["m0_elevation_err_deg"]
    theta_in = (t["mean_turning_low_deg"] <= t["true_turning_deg"]) & (
        t["true_turning_deg"] <= t["mean_turning_high_deg"]
    )
    print(
        f"{what}: {len(t)} particles; labels = truth {100 * label.mean():.1f} % "
        f"({', '.join(f'{k} {int(((t.true_label == k) & label).sum())}/{int((t.true_label == k).sum())}' for k in ('regular', 'anomalous', 'straight'))}); "
        f"converged {100 * ok.mean():.1f} %; median |m0| error {100 * np.median(norm_err[ok]):.2f} %, "
        f"|elevation| error {np.median(elev_err[ok]):.2f} deg; |m0| within 1.96 SE "
        f"{100 * np.mean(z_norm[ok] <= 1.96):.0f} %, elevation {100 * np.mean(z_elev[ok] <= 1.96):.0f} %; "
        f"theta interval covers {100 * theta_in.mean():.0f} %; wrong labels not marked uncertain "
        f"{int((~label & ~t['label_uncertain'].to_numpy(bool)).sum())}; {seconds:.0f} s",
        flush=True,
    )
    pure = (t["purity"] == 1.0).to_numpy(bool)
    print(
        f"   links: {int(pure.sum())} particles hold one roller only, converged "
        f"{int((ok & pure).sum())} ({100 * ok[pure].mean():.1f} %); {int((~pure).sum())} hold "
        f"frames of another roller (trackpy's links), converged {int((ok & ~pure).sum())}",
        flush=True,
    )


if __name__ == "__main__":
    main()
