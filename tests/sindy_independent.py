"""Trajectories from an integrator that is not the project's simulator, in the documented
dataset format (docs/file-format.md), for testing ``fit-sindy`` on data it did not make.

The continuous equations of docs/model.md are integrated with scipy's ``solve_ivp`` (DOP853,
rtol 1e-10) in SI units, written out by hand: nothing from ``reference_model`` or
``mqr_discover`` computes a trajectory here. The state is the moment m (3), the direction φ of
the electric velocity (|v_e| = v0 is conserved) and the position; the field is
B(t) = B0 (cos ωt, −sin ωt).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

FREQUENCIES_HZ = (0.46, 0.86, 1.5, 2.0, 2.75)
FIELDS_MT = (6.0, 11.2, 16.0)


def _rhs(t: float, y: np.ndarray, p: dict[str, float]) -> np.ndarray:
    mx, my, mz, phi = y[0], y[1], y[2], y[3]
    w = 2 * math.pi * p["f"]
    bx, by = p["B0"] * math.cos(w * t), -p["B0"] * math.sin(w * t)
    g = p["a"] * p["mu_t"]
    c = p["mu_r"] / (p["a"] * p["mu_t"])
    vx = p["v0"] * math.cos(phi) + g * mz * bx
    vy = p["v0"] * math.sin(phi) + g * mz * by
    om = np.array([-c * vy, c * vx, p["mu_perp"] * (mx * by - my * bx)])
    dm = np.cross(om, np.array([mx, my, mz]))
    return np.array([dm[0], dm[1], dm[2], om[2], vx, vy])


def write_independent_dataset(
    out: Path,
    *,
    mu_r: float,
    mu_perp: float,
    mu_t: float,
    seed: int,
    n_per_block: int = 8,
    duration_s: float = 2.0,
    interval_s: float = 0.005,
    radius_m: float = 10.8e-6,
    state_mobilities: bool = False,
    frequencies_hz: tuple[float, ...] = FREQUENCIES_HZ,
    fields_mT: tuple[float, ...] = FIELDS_MT,
) -> Path:
    """Write ``manifest.json``, ``rollers.parquet`` and ``trajectories.parquet`` into ``out``.

    The manifest states no mobilities (``null``) unless ``state_mobilities``; the initial
    conditions follow the paper's ranges (v0 20–200 µm/s, |m0| 3e-13–3e-11 A m², directions
    uniform), drawn with ``seed``.
    """
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True)
    n_steps = round(duration_s / interval_s)
    t_eval = np.arange(n_steps + 1) * interval_s
    rollers, frames = [], []
    rid = 0
    for b0 in fields_mT:
        for f in frequencies_hz:
            for _ in range(n_per_block):
                v0 = rng.uniform(20.0, 200.0)
                psi = rng.uniform(0.0, 2 * math.pi)
                norm = rng.uniform(3e-13, 3e-11)
                u = rng.normal(size=3)
                m0 = norm * u / np.linalg.norm(u)
                p = {
                    "f": f,
                    "B0": b0 * 1e-3,
                    "a": radius_m,
                    "mu_r": mu_r,
                    "mu_perp": mu_perp,
                    "mu_t": mu_t,
                    "v0": v0 * 1e-6,
                }
                sol = solve_ivp(
                    _rhs,
                    (0.0, t_eval[-1]),
                    [*m0, psi, 0.0, 0.0],
                    method="DOP853",
                    t_eval=t_eval,
                    rtol=1e-10,
                    atol=[1e-24] * 3 + [1e-12] * 3,
                    args=(p,),
                )
                assert sol.success, sol.message
                mx, my, mz, phi, x, y = sol.y
                w = 2 * math.pi * f
                bx, by = b0 * np.cos(w * t_eval), -b0 * np.sin(w * t_eval)
                g = radius_m * mu_t
                vx = v0 * np.cos(phi) + g * mz * bx * 1e-3 * 1e6
                vy = v0 * np.sin(phi) + g * mz * by * 1e-3 * 1e6
                frames.append(
                    pd.DataFrame(
                        {
                            "roller_id": rid,
                            "t_s": t_eval,
                            "x_um": x * 1e6,
                            "y_um": y * 1e6,
                            "vx_um_s": vx,
                            "vy_um_s": vy,
                            "mx_Am2": mx,
                            "my_Am2": my,
                            "mz_Am2": mz,
                            "Bx_mT": bx,
                            "By_mT": by,
                            "dBx_mT_s": -b0 * w * np.sin(w * t_eval),
                            "dBy_mT_s": -b0 * w * np.cos(w * t_eval),
                        }
                    )
                )
                ang = np.arctan2(vy, vx)
                turn = np.degrees(np.angle(np.exp(1j * np.diff(ang)))).mean()
                label = "anomalous" if turn > 0.01 else ("regular" if turn < -0.01 else "straight")
                rollers.append(
                    {
                        "roller_id": rid,
                        "frequency_hz": f,
                        "field_mT": b0,
                        "m0_x_Am2": m0[0],
                        "m0_y_Am2": m0[1],
                        "m0_z_Am2": m0[2],
                        "m0_norm_Am2": norm,
                        "m0_elevation_deg": math.degrees(math.asin(m0[2] / norm)),
                        "m0_azimuth_deg": math.degrees(math.atan2(m0[1], m0[0])),
                        "v0_um_s": v0,
                        "psi_deg": math.degrees(psi),
                        "mean_turning_deg": turn,
                        "label": label,
                        "mean_speed_um_s": float(np.mean(np.hypot(vx, vy))),
                    }
                )
                rid += 1
    table = pd.DataFrame(rollers)
    table.to_parquet(out / "rollers.parquet", index=False)
    pd.concat(frames, ignore_index=True).to_parquet(out / "trajectories.parquet", index=False)
    mobilities = (
        {"mu_r": mu_r, "mu_perp": mu_perp, "mu_t": mu_t}
        if state_mobilities
        else {"mu_r": None, "mu_perp": None, "mu_t": None}
    )
    # The minimal manifest (docs/file-format.md): the counts, blocks and numbers of rollers and
    # trajectories are computed from the tables by the reader.
    manifest = {
        "schema_version": 1,
        "package": "independent solve_ivp writer",
        "parameters": {"radius_m": radius_m, "field_T": None, **mobilities},
        "sample_interval_s": interval_s,
        "duration_s": duration_s,
        "label_threshold_deg": 0.01,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return out
