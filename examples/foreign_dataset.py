"""A dataset made by another simulator, with the minimal manifest (docs/file-format.md).

The model's continuous equations (docs/model.md) are integrated with scipy's ``solve_ivp``
(DOP853), all rollers of a (field, frequency) block at once; nothing here comes from
mqr-discover. The directory it writes runs through ``fit-sindy``, ``predict-anomaly`` and
``explain``::

    python examples/foreign_dataset.py runs/foreign
    mqr-discover fit-sindy --data runs/foreign --out runs/foreign-sindy
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

RADIUS_M, MU = 10.8e-6, 2e13  # the particle radius [m]; mu_r = mu_perp = mu_t [1/(N m s)]
INTERVAL_S, THRESHOLD_DEG = 0.01, 0.01  # label samples [s]; straight if |mean turn| <= this


def rhs(t, y, f_hz, b0_T, v0_m_s):
    """d/dt of (mx, my, mz, phi, x, y), each a row of N rollers (SI)."""
    mx, my, mz, phi = y.reshape(6, -1)[:4]
    w = 2 * np.pi * f_hz
    bx, by = b0_T * np.cos(w * t), -b0_T * np.sin(w * t)  # turning clockwise, +x at t = 0
    vx = v0_m_s * np.cos(phi) + RADIUS_M * MU * mz * bx
    vy = v0_m_s * np.sin(phi) + RADIUS_M * MU * mz * by
    c = MU / (RADIUS_M * MU)
    ox, oy, oz = -c * vy, c * vx, MU * (mx * by - my * bx)
    return np.concatenate([oy * mz - oz * my, oz * mx - ox * mz, ox * my - oy * mx, oz, vx, vy])


def write(
    out,
    *,
    n_per_block=60,
    keep=2,
    duration_s=2.0,
    seed=0,
    frequencies_hz=(1.5, 2.0),
    fields_mT=(6.0, 11.2, 16.0),
):
    """Write manifest.json, rollers.parquet and trajectories.parquet into ``out``."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration_s / INTERVAL_S) + 1) * INTERVAL_S
    rollers, trajectories, next_id = [], [], 0
    for b0 in fields_mT:
        for f in frequencies_hz:
            n = n_per_block
            v0 = rng.uniform(20.0, 200.0, n)  # [um/s]
            psi = rng.uniform(0.0, 2 * np.pi, n)
            u = rng.normal(size=(n, 3))
            m0 = rng.uniform(3e-13, 3e-11, n)[:, None] * u / np.linalg.norm(u, axis=1)[:, None]
            y0 = np.concatenate([m0.T.ravel(), psi, np.zeros(2 * n)])
            sol = solve_ivp(
                rhs,
                (0, t[-1]),
                y0,
                t_eval=t,
                method="DOP853",
                rtol=1e-9,
                atol=np.repeat([1e-22, 1e-22, 1e-22, 1e-9, 1e-12, 1e-12], n),
                args=(f, b0 * 1e-3, v0 * 1e-6),
            )
            mx, my, mz, phi, x, y = sol.y.reshape(6, n, -1)
            bx, by = b0 * np.cos(2 * np.pi * f * t), -b0 * np.sin(2 * np.pi * f * t)  # [mT]
            g = RADIUS_M * MU * 1e-3 * 1e6  # mz [A m^2] times B [mT] -> um/s
            vx = v0[:, None] * np.cos(phi) + g * mz * bx
            vy = v0[:, None] * np.sin(phi) + g * mz * by
            turn = np.arctan2(
                vx[:, :-1] * vy[:, 1:] - vy[:, :-1] * vx[:, 1:],
                vx[:, :-1] * vx[:, 1:] + vy[:, :-1] * vy[:, 1:],
            )
            theta = np.degrees(turn.mean(axis=1))
            ids = next_id + np.arange(n)
            next_id += n
            norm = np.linalg.norm(m0, axis=1)
            rollers.append(
                pd.DataFrame(
                    {
                        "roller_id": ids,
                        "frequency_hz": f,
                        "field_mT": b0,
                        "m0_x_Am2": m0[:, 0],
                        "m0_y_Am2": m0[:, 1],
                        "m0_z_Am2": m0[:, 2],
                        "m0_norm_Am2": norm,
                        "m0_elevation_deg": np.degrees(np.arcsin(m0[:, 2] / norm)),
                        "m0_azimuth_deg": np.degrees(np.arctan2(m0[:, 1], m0[:, 0])),
                        "v0_um_s": v0,
                        "psi_deg": np.degrees(psi),
                        "mean_turning_deg": theta,
                        "label": np.where(
                            theta > THRESHOLD_DEG,
                            "anomalous",
                            np.where(theta < -THRESHOLD_DEG, "regular", "straight"),
                        ),
                        "mean_speed_um_s": np.hypot(vx, vy).mean(axis=1),
                    }
                )
            )
            w = 2 * np.pi * f
            for k in range(keep):
                trajectories.append(
                    pd.DataFrame(
                        {
                            "roller_id": ids[k],
                            "t_s": t,
                            "x_um": x[k] * 1e6,
                            "y_um": y[k] * 1e6,
                            "vx_um_s": vx[k],
                            "vy_um_s": vy[k],
                            "mx_Am2": mx[k],
                            "my_Am2": my[k],
                            "mz_Am2": mz[k],
                            "Bx_mT": bx,
                            "By_mT": by,
                            "dBx_mT_s": -b0 * w * np.sin(w * t),
                            "dBy_mT_s": -b0 * w * np.cos(w * t),
                        }
                    )
                )
    out = Path(out)
    out.mkdir(parents=True)
    pd.concat(rollers).to_parquet(out / "rollers.parquet", index=False)
    pd.concat(trajectories).to_parquet(out / "trajectories.parquet", index=False)
    manifest = {  # the minimal manifest: the counts and the rest are computed by the reader
        "schema_version": 1,
        "parameters": {"radius_m": RADIUS_M, "mu_r": MU, "mu_perp": MU, "mu_t": MU},
        "sample_interval_s": INTERVAL_S,
        "duration_s": duration_s,
        "label_threshold_deg": THRESHOLD_DEG,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return out


if __name__ == "__main__":
    write(sys.argv[1])
