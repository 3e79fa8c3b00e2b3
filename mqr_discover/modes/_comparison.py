"""The paper's statements about trajectory shapes (Sec. III–IV, Figs. 1–3, S1–S4) and speeds
(Fig. 2) against a campaign, as data: ``modes_comparison.json`` / ``.md``.

Every entry has the schema of ``paper_comparison.json`` (:mod:`mqr_discover.anomaly`) and a
status of :data:`~mqr_discover.anomaly._verdicts.STATUSES` or ``no-statement``, decided by a rule
that quotes its numbers, so that each statement can come out either way:

- an example trajectory of the paper (one roller at one frequency) *agrees* when its mode is
  the commonest of the simulated rollers of that label at that frequency, *partly* when the
  mode occurs without being the commonest, *differs* when it
  does not occur; a frequency the campaign does not simulate has no statement;
- a trend across frequency bands *agrees* when each step is beyond sampling noise (two-sample
  score z above ``z_noise``) in the paper's direction, *partly* when one is, *differs* else;
- a speed of Fig. 2 (one experimental roller) *agrees* inside the central 80 % of the
  simulated anomalous rollers' mean speeds at that frequency, *close* inside their range,
  *differs* outside.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from reference_model import STOP_SPEED_UM_S

from .._stats import fraction_interval, two_sample_z
from ..anomaly._verdicts import NO_STATEMENT, Part, Verdict

#: Sampling noise of a trend: |z| at most this is no difference.
Z_NOISE = 3.0
#: The paper's frequency bands of its helical statement [Hz].
BANDS_HZ: dict[str, tuple[float, float]] = {
    "low": (0.2, 0.6),
    "mid": (0.86, 1.5),
    "high": (2.0, 2.75),
}
#: Fig. 2 (experiment): anomalous rollers' mean speeds [µm/s] by frequency [Hz] (the text says
#: 0.2 Hz for the first, the caption 0.26 Hz: both are checked where simulated).
FIG2_SPEEDS_UM_S: dict[float, float] = {0.2: 132.2, 0.26: 132.2, 0.46: 126.3, 0.86: 40.7}
#: Fig. 2 at 0.86 Hz: speed minima, and those at zero speed.
FIG2_MINIMA, FIG2_STOPS = 12, 10

SOURCE = "Cenev, Havu & Timonen, Sec. III–IV, Figs. 1–3, S1–S4"

#: Statement key -> (row label, what the paper says).
MODE_STATEMENTS: dict[str, tuple[str, str]] = {
    "helical_common": (
        "regular motion is mostly helical",
        "regular motion: helical (CW loops that translate), very common",
    ),
    "circular_examples": (
        "circular regular trajectories at 0.26 and 1.0 Hz",
        "simulated: circular trajectories at 0.26 Hz and 1.0 Hz",
    ),
    "regular_circular": (
        "regular motion often purely circular",
        "the regular motion is often purely circular, whereas the anomalous motion resembles a "
        "polygon (a sharp turn, > 90° between 10 ms samples, in most anomalous rollers and "
        "more often than in regular ones)",
    ),
    "helical_with_frequency": (
        "helical nature grows with frequency",
        "helical nature not well captured at 0.2–0.6 Hz, apparent at 0.86–1.5 Hz, more "
        "pronounced at 2–2.75 Hz",
    ),
    "wavy_high_frequency": (
        "helical-wavy commoner at 2–2.75 Hz",
        "helical-wavy (CW helical with a changing sign of curvature) more common for higher "
        "frequencies (2 to 2.75 Hz); wavy helical simulated at 2.75 Hz",
    ),
    "wavy_all_ranges": (
        "wavy trajectories in all frequency ranges",
        "the wavy characteristics can be seen in all frequency ranges",
    ),
    "anomalous_0.2": ("anomalous at 0.2 Hz: open loop", "at 0.2 Hz an open (incomplete) loop"),
    "anomalous_0.46": ("anomalous at 0.46 Hz: closed loop", "at 0.46 Hz a single closed loop"),
    "anomalous_0.86": ("anomalous at 0.86 Hz: wavy", "at 0.86 Hz wavy but unclosed"),
    "fig2_speeds": (
        "Fig. 2: anomalous rollers' mean speeds",
        "mean speeds 132.2, 126.3 and 40.7 µm/s at 0.2 (caption: 0.26), 0.46 and 0.86 Hz",
    ),
    "fig2_stops": (
        "Fig. 2: an anomalous roller stops at most speed minima (0.86 Hz)",
        f"at 0.86 Hz the speed has {FIG2_MINIMA} local minima and reaches zero in {FIG2_STOPS} "
        "of them: the roller stops and changes direction",
    ),
}


def _near(rollers: pd.DataFrame, f: float) -> pd.DataFrame:
    return rollers[np.isclose(rollers["frequency_hz"].to_numpy(np.float64), f)]


def _in_band(rollers: pd.DataFrame, band: tuple[float, float]) -> pd.DataFrame:
    f = rollers["frequency_hz"].to_numpy(np.float64)
    return rollers[(f >= band[0] - 1e-9) & (f <= band[1] + 1e-9)]


def _share(rows: pd.DataFrame, modes: tuple[str, ...], label: str) -> tuple[int, int]:
    of = rows[rows["label"].astype(str) == label]
    return int(of["mode"].astype(str).isin(modes).sum()), len(of)


def _pct(k: int, n: int) -> str:
    if n == 0:
        return "no rollers"
    low, high = fraction_interval(k, n)
    return f"{k}/{n} = {100 * k / n:.1f} % (95 % CI {100 * float(low):.1f}–{100 * float(high):.1f})"


def _example(rollers: pd.DataFrame, f: float, label: str, mode: str, name: str) -> Part:
    rows = _near(rollers, f)
    if len(rows) == 0:
        return Part(name, NO_STATEMENT, f"{f:g} Hz is not in this campaign")
    of = rows[rows["label"].astype(str) == label]
    if len(of) == 0:
        return Part(name, "differs", f"no {label} roller at {f:g} Hz (of {len(rows)})")
    counts = of["mode"].astype(str).value_counts()
    k = int(counts.get(mode, 0))
    commonest = str(counts.index[0])
    shares = ", ".join(f"{m} {int(c)}" for m, c in counts.items())
    head = f"{label} rollers at {f:g} Hz: {shares} (of {len(of)})"
    if commonest == mode:
        return Part(name, "agrees", f"{head}: {mode} is the commonest")
    if k > 0:
        return Part(name, "partly", f"{head}: {mode} occurs, {commonest} is commoner")
    return Part(name, "differs", f"{head}: no {mode}")


def _trend(steps: list[tuple[str, int, int, str, int, int]], name: str) -> Part:
    """Each step (a, ka, na, b, kb, nb) must rise from a to b beyond noise."""
    held, texts = 0, []
    for a, ka, na, b, kb, nb in steps:
        if na == 0 or nb == 0:
            return Part(name, NO_STATEMENT, f"no rollers in the {a if na == 0 else b} band")
        z = float(two_sample_z(kb, nb, ka, na))
        held += z > Z_NOISE
        texts.append(f"{a} {100 * ka / na:.1f} % → {b} {100 * kb / nb:.1f} % (z = {z:+.1f})")
    status = "agrees" if held == len(steps) else ("partly" if held else "differs")
    return Part(name, status, "; ".join(texts))


def _helical_common(r: pd.DataFrame) -> Verdict:
    helical = ("helical", "helical-wavy")
    k, n = _share(r, helical, "regular")
    counts = r[r["label"].astype(str) == "regular"]["mode"].astype(str).value_counts()
    if n == 0:
        return Verdict.of(Part("share", "differs", "no regular roller"))
    low, _ = fraction_interval(k, n)
    text = f"helical or helical-wavy: {_pct(k, n)} of regular rollers; commonest {counts.index[0]}"
    if float(low) > 0.5:
        return Verdict.of(Part("share", "agrees", f"{text}: a majority"))
    status = "partly" if counts.index[0] in helical else "differs"
    return Verdict.of(Part("share", status, f"{text}: not a majority"))


def _circular_examples(r: pd.DataFrame) -> Verdict:
    return Verdict.of(*(_example(r, f, "regular", "circular", f"{f:g} Hz") for f in (0.26, 1.0)))


def _regular_circular(r: pd.DataFrame) -> Verdict:
    k, n = _share(r, ("circular",), "regular")
    counts = r[r["label"].astype(str) == "regular"]["mode"].astype(str).value_counts()
    if n == 0:
        return Verdict.of(Part("circular", "differs", "no regular roller"))
    text = f"circular: {_pct(k, n)} of regular rollers"
    status = "agrees" if counts.index[0] == "circular" else ("partly" if k > 0 else "differs")
    return Verdict.of(
        Part("circular", status, f"{text} (commonest: {counts.index[0]})"), _polygon(r)
    )


def _polygon(r: pd.DataFrame) -> Part:
    """ "The anomalous motion resembles a polygon": curvature in corners, measured as at least
    one sharp turn (more than 90° between 10 ms samples), more often than regular rollers."""
    if "sharp_turns" not in r:
        return Part("polygon", NO_STATEMENT, "this table holds no sharp-turn counts")
    label = r["label"].astype(str)
    sharp = r["sharp_turns"].to_numpy(np.float64) >= 1
    ka, na = int(sharp[label == "anomalous"].sum()), int((label == "anomalous").sum())
    kr, nr = int(sharp[label == "regular"].sum()), int((label == "regular").sum())
    if na == 0 or nr == 0:
        return Part("polygon", NO_STATEMENT, "no anomalous or no regular roller to compare")
    z = float(two_sample_z(ka, na, kr, nr))
    text = (
        f"a sharp turn (> 90° in 10 ms, a corner) in {_pct(ka, na)} of anomalous and "
        f"{_pct(kr, nr)} of regular rollers (z = {z:.3g})"
    )
    low, _ = fraction_interval(ka, na)
    if z > 1.96 and float(low) > 0.5:
        return Part("polygon", "agrees", f"{text}: most anomalous paths have corners")
    if z > 1.96:
        return Part("polygon", "partly", f"{text}: commoner among anomalous, not most of them")
    return Part("polygon", "differs", f"{text}: anomalous paths have no more corners")


def _bands(r: pd.DataFrame, modes: tuple[str, ...]) -> list[tuple[str, int, int]]:
    return [(name, *_share(_in_band(r, band), modes, "regular")) for name, band in BANDS_HZ.items()]


def _helical_with_frequency(r: pd.DataFrame) -> Verdict:
    (a, ka, na), (b, kb, nb), (c, kc, nc) = _bands(r, ("helical", "helical-wavy"))
    return Verdict.of(
        _trend([(a, ka, na, b, kb, nb)], "low→mid"), _trend([(b, kb, nb, c, kc, nc)], "mid→high")
    )


def _wavy_high_frequency(r: pd.DataFrame) -> Verdict:
    f = r["frequency_hz"].to_numpy(np.float64)
    high, rest = r[f >= 2.0 - 1e-9], r[f < 2.0 - 1e-9]
    kh, nh = _share(high, ("helical-wavy",), "regular")
    kr, nr = _share(rest, ("helical-wavy",), "regular")
    return Verdict.of(
        _trend([("below 2 Hz", kr, nr, "2–2.75 Hz", kh, nh)], "share"),
        _example(r, 2.75, "regular", "helical-wavy", "2.75 Hz"),
    )


def _wavy_all_ranges(r: pd.DataFrame) -> Verdict:
    parts = []
    for name, band in BANDS_HZ.items():
        rows = _in_band(r, band)
        wavy = rows["mode"].astype(str).isin(("helical-wavy", "wavy"))
        k, n = int(wavy.sum()), len(rows)
        if n == 0:
            parts.append(Part(name, NO_STATEMENT, f"no rollers at {band[0]:g}–{band[1]:g} Hz"))
            continue
        status = "agrees" if k > 0 else "differs"
        parts.append(Part(name, status, f"{band[0]:g}–{band[1]:g} Hz: wavy {_pct(k, n)}"))
    return Verdict.of(*parts)


def _fig2_speeds(r: pd.DataFrame) -> Verdict:
    parts = []
    for f, paper in FIG2_SPEEDS_UM_S.items():
        rows = _near(r, f)
        rows = rows[rows["label"].astype(str) == "anomalous"]
        if len(rows) == 0:
            status = NO_STATEMENT if len(_near(r, f)) == 0 else "differs"
            why = "not in this campaign" if status == NO_STATEMENT else "no anomalous roller"
            parts.append(Part(f"{f:g} Hz", status, f"{f:g} Hz: {why}"))
            continue
        v = rows["mean_speed_um_s"].to_numpy(np.float64)
        p10, p50, p90 = np.percentile(v, [10, 50, 90])
        head = (
            f"{f:g} Hz: paper {paper:g} µm/s; simulated anomalous median {p50:.1f}, "
            f"10–90 % {p10:.1f}–{p90:.1f}, range {v.min():.1f}–{v.max():.1f} (n = {len(v)})"
        )
        if p10 <= paper <= p90:
            parts.append(Part(f"{f:g} Hz", "agrees", head))
        elif v.min() <= paper <= v.max():
            parts.append(Part(f"{f:g} Hz", "close", head))
        else:
            parts.append(Part(f"{f:g} Hz", "differs", head))
    return Verdict.of(*parts)


def _fig2_stops(r: pd.DataFrame) -> Verdict:
    rows = _near(r, 0.86)
    if len(rows) == 0:
        return Verdict.of(Part("stops", NO_STATEMENT, "0.86 Hz is not in this campaign"))
    rows = rows[rows["label"].astype(str) == "anomalous"]
    if len(rows) == 0:
        return Verdict.of(Part("stops", "differs", "no anomalous roller at 0.86 Hz"))
    minima = rows["speed_minima"].to_numpy(np.int64)
    stops = rows["stops"].to_numpy(np.int64)
    most = int(np.sum((minima > 0) & (2 * stops > minima)))
    anyone = int(np.sum(stops > 0))
    head = (
        f"anomalous rollers at 0.86 Hz (n = {len(rows)}): median {np.median(minima):g} speed "
        f"minima, {anyone} with a stop (speed < {STOP_SPEED_UM_S:g} µm/s at a minimum), "
        f"{most} stopping at most of their minima"
    )
    if most > 0:
        return Verdict.of(Part("stops", "agrees", head))
    return Verdict.of(Part("stops", "partly" if anyone else "differs", head))


RULES: dict[str, Callable[[pd.DataFrame], Verdict]] = {
    "helical_common": _helical_common,
    "circular_examples": _circular_examples,
    "regular_circular": _regular_circular,
    "helical_with_frequency": _helical_with_frequency,
    "wavy_high_frequency": _wavy_high_frequency,
    "wavy_all_ranges": _wavy_all_ranges,
    "anomalous_0.2": lambda r: Verdict.of(_example(r, 0.2, "anomalous", "open-loop", "0.2 Hz")),
    "anomalous_0.46": lambda r: Verdict.of(_example(r, 0.46, "anomalous", "loop", "0.46 Hz")),
    "anomalous_0.86": lambda r: Verdict.of(_example(r, 0.86, "anomalous", "wavy", "0.86 Hz")),
    "fig2_speeds": _fig2_speeds,
    "fig2_stops": _fig2_stops,
}


def compare_modes(
    rollers: pd.DataFrame, *, model: str = "this campaign", sampling: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Every mode and speed statement of the paper measured on a campaign.

    Parameters
    ----------
    rollers : DataFrame
        ``rollers.parquet`` rows with ``label``, ``mode``, ``frequency_hz``,
        ``mean_speed_um_s``, ``speed_minima``, ``stops``.
    model : str
        The campaign's name in the entries.
    sampling : dict, optional
        How the campaign drew its rollers (recorded).

    Returns
    -------
    list of dict
        The entries of ``modes_comparison.json``, the schema of ``paper_comparison.json``.
    """
    entries = []
    for key, (label, paper) in MODE_STATEMENTS.items():
        verdict = RULES[key](rollers)
        entries.append(
            {
                "model": model,
                "statement": key,
                "label": label,
                "paper": paper,
                "status": verdict.status,
                "reason": verdict.reason,
                "reading": "rates",
                "parts": [p.to_dict() for p in verdict.parts],
                "other_reading": None,
                "readings_differ": False,
                "classifier": None,
                "numbers": {},
                "source": SOURCE,
                "sampling": dict(sampling or {}),
                "n_rollers": len(rollers),
            }
        )
    return entries
