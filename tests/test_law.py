"""The moment law from positions alone (``fit-sindy --tracks``): the general kernel, the
candidate terms, the selection on tiny synthetic recordings, and the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

from mqr_discover.law import (
    TERMS,
    MomentLawSettings,
    fit_moment_law,
    law_positions,
    term_vectors,
)
from mqr_discover.law._fit import Solution
from mqr_discover.tracks import InferSettings, TracksSettings, analyze_tracks
from reference_model import (
    PAM2_PER_AM2,
    CampaignDesign,
    InputError,
    RollerParameters,
    Shooter,
)

FPS = 25.0
N_FRAMES = 51
FREQUENCY_HZ = 1.5


def _coefficients(params: RollerParameters, alignment: float = 0.0) -> tuple[np.ndarray, float]:
    """The paper's law at ``params`` in scaled units, plus an alignment term."""
    return np.array([params.c * 1e-6, params.mu_perp * 1e-15, alignment, 0.0, 0.0]), params.g * 1e-9


def test_paper_law_reproduces_the_reference_positions() -> None:
    params = RollerParameters(mu_perp=8e13, mu_t=3.5e13)
    rng = np.random.default_rng(7)
    m = rng.normal(size=(16, 3)) * 6.0
    v_e = rng.normal(size=(16, 2)) * 80.0
    shooter = Shooter(FREQUENCY_HZ, 11.2, params, 0.005, 0.02, 101)
    ref = shooter.positions(m / PAM2_PER_AM2, v_e)
    coef, g = _coefficients(params)
    out = law_positions(
        m,
        v_e,
        coef,
        g,
        frequency_hz=FREQUENCY_HZ,
        field_mT=11.2,
        dt_s=0.005,
        frame_interval_s=0.02,
        n_frames=101,
    )
    assert np.max(np.abs(out - ref)) < 1e-9 * max(1.0, float(np.max(np.abs(ref))))


def test_every_term_preserves_the_moment_norm() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        m, v, b = rng.normal(size=3) * 5, rng.normal(size=2) * 50, rng.normal(size=2) * 10
        terms = term_vectors(m, v, b)
        assert terms.shape == (len(TERMS), 3)
        scale = np.linalg.norm(terms, axis=1) * np.linalg.norm(m) + 1e-300
        assert np.all(np.abs(terms @ m) <= 1e-12 * scale)


def test_extra_terms_change_the_positions() -> None:
    params = RollerParameters()
    m = np.array([[3.0, -2.0, 6.0]])
    v_e = np.array([[60.0, 20.0]])
    base, g = _coefficients(params)
    kw = {
        "frequency_hz": 1.0,
        "field_mT": 11.2,
        "dt_s": 0.005,
        "frame_interval_s": 0.04,
        "n_frames": 51,
    }
    ref = law_positions(m, v_e, base, g, **kw)  # type: ignore[arg-type]
    for k, size in ((2, 0.01), (3, 0.05), (4, 0.5)):  # natural sizes of each unit
        coef = base.copy()
        coef[k] = size
        moved = law_positions(m, v_e, coef, g, **kw)  # type: ignore[arg-type]
        assert np.max(np.abs(moved - ref)) > 0.1, TERMS[k]


def _table(params: RollerParameters, alignment: float, seed: int, n: int) -> pd.DataFrame:
    """A trackpy table (y down) of rollers under the paper's law plus an alignment term, every
    roller seen from frame 0 with the field along +x there."""
    initial = CampaignDesign(frequencies_hz=(FREQUENCY_HZ,), n_per_frequency=n).sample(seed)
    psi = np.radians(initial.psi_deg)
    v_e = initial.v0_um_s[:, None] * np.column_stack((np.cos(psi), np.sin(psi)))
    coef, g = _coefficients(params, alignment)
    pos = law_positions(
        initial.m0_Am2 * PAM2_PER_AM2,
        v_e,
        coef,
        g,
        frequency_hz=FREQUENCY_HZ,
        field_mT=11.2,
        dt_s=0.005,
        frame_interval_s=1.0 / FPS,
        n_frames=N_FRAMES,
    )
    rng = np.random.default_rng(seed)
    xy = pos + rng.uniform(0, 1000, (n, 1, 2)) + 0.1 * rng.standard_normal(pos.shape)
    return pd.DataFrame(
        {
            "frame": np.tile(np.arange(N_FRAMES), n),
            "particle": np.repeat(initial.roller_id, N_FRAMES),
            "x": xy[:, :, 0].ravel(),
            "y": -xy[:, :, 1].ravel(),
        }
    )


def _tracks_dir(root: Path, name: str, alignment: float, seed: int, n: int) -> Path:
    table = _table(RollerParameters(), alignment, seed, n)
    settings = TracksSettings(
        1.0 / FPS,
        1.0,
        FREQUENCY_HZ,
        infer=True,
        n_bootstrap=0,
        fit=InferSettings(n_starts=64, max_rounds=2),
    )
    out = root / name
    analyze_tracks(table, settings).save(out)
    return out


@pytest.fixture(scope="module")
def null_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _tracks_dir(tmp_path_factory.mktemp("law"), "null", 0.0, 11, 5)


@pytest.fixture(scope="module")
def planted_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _tracks_dir(tmp_path_factory.mktemp("law"), "planted", 0.02, 12, 5)


def test_null_recording_selects_the_papers_law(null_dir: Path) -> None:
    result = fit_moment_law([null_dir])
    assert result.selected == ("rolling", "spin")
    for name in ("mu_perp/mu_r", "mu_t/mu_r"):
        assert result.ratios[name]["value"] == pytest.approx(1.0, rel=0.02)
    assert result.chi2_per_dof["selected"]["chi2_per_dof"] == pytest.approx(1.0, abs=0.3)
    assert result.terms["alignment"].lr_p is not None
    assert "-spin" in result.chi2_per_dof and "+alignment" in result.chi2_per_dof
    assert result.n_informing == len(result.particles)  # none improbable under its noise
    chi2 = result.chi2_per_dof["selected"]["chi2"]
    for change, law in result.chi2_per_dof.items():  # a law holding another fits at least as well
        assert not change.startswith("+") or law["chi2"] <= chi2 * (1 + 1e-9), change


def test_planted_alignment_is_recovered(planted_dir: Path) -> None:
    result = fit_moment_law([planted_dir])
    assert result.selected == ("rolling", "spin", "alignment")
    align = result.terms["alignment"]
    assert align.coefficient == pytest.approx(0.02, rel=0.1)
    assert align.low is not None and align.high is not None and align.low < align.high
    assert align.loo_p is not None and align.loo_p < 1e-6  # carried by every particle


def test_a_particle_improbable_under_its_noise_is_left_out(tmp_path: Path) -> None:
    """A roller wiggling by 0.18 µm at 6 Hz on top of the law (another motion: χ²/dof about
    2.6 at 0.1 µm noise, under 5 × the others' median) is left out; the rest select the
    paper's law."""
    table = _table(RollerParameters(), 0.0, 11, 5)
    wiggled = table["particle"] == table["particle"].iloc[0]
    t = table.loc[wiggled, "frame"].to_numpy() / FPS
    table.loc[wiggled, "x"] += 0.18 * np.sin(2 * np.pi * 6.0 * t)
    table.loc[wiggled, "y"] += 0.18 * np.cos(2 * np.pi * 6.0 * t)
    settings = TracksSettings(
        1.0 / FPS, 1.0, FREQUENCY_HZ, infer=True, n_bootstrap=0, fit=InferSettings(n_starts=64)
    )
    analyze_tracks(table, settings).save(tmp_path / "wiggled")
    result = fit_moment_law([tmp_path / "wiggled"])
    informs = {p["particle"]: p["informs"] for p in result.particles}
    assert informs.pop(int(table["particle"].iloc[0])) is False
    assert all(informs.values())
    assert result.selected == ("rolling", "spin")


def _solution(chi2_each: list[float], dof: int = 3000) -> Solution:
    each = np.array(chi2_each)
    return Solution(
        ("spin",),
        np.zeros(3),
        np.zeros((len(each), 5)),
        (0,),
        each,
        float(np.nansum(each)),
        dof + 10,
        dof,
        np.eye(1),
        0,
    )


def test_a_term_one_particle_alone_calls_for_fails_with_it_left_out() -> None:
    """Δχ² = 30 on 1 degree of freedom (p = 4e-8): carried by one particle, the test with it
    left out has nothing left (p = 1); shared by three, it keeps Δχ² = 20 (p = 7.7e-6)."""
    from scipy.stats import chi2

    from mqr_discover.law._select import loo_test, lr_test

    big = _solution([100.0, 100.0, 100.0, np.nan])
    alone = _solution([100.0, 100.0, 130.0, np.nan])
    assert lr_test(alone, big)[1] == pytest.approx(chi2.sf(30.0, 1))
    assert loo_test(alone, big) == (1.0, 2)
    shared = _solution([110.0, 110.0, 110.0, np.nan])
    p, _ = loo_test(shared, big)
    assert p == pytest.approx(chi2.sf(20.0, 1))
    # the largest share goes, whatever the others' signs: Δχ² 30 - 20
    mixed = _solution([95.0, 115.0, 120.0, np.nan])
    assert loo_test(mixed, big) == (pytest.approx(chi2.sf(10.0, 1)), 2)
    # a particle the smaller law does not explain is spared: the next largest share goes
    spared = np.array([False, False, True, False])
    assert loo_test(mixed, big, spared) == (pytest.approx(chi2.sf(15.0, 1)), 1)
    assert loo_test(alone, big, np.array([True, True, True, False])) == (
        pytest.approx(chi2.sf(30.0, 1)),
        -1,
    )


def test_cli_writes_the_law(null_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "law"
    assert run_cli("fit-sindy", "--tracks", str(null_dir), "--out", str(out)) == 0
    payload = json.loads((out / "sindy.json").read_text())
    law = payload["moment_law"]
    assert law["selected"] == ["rolling", "spin"]
    assert set(law["terms"]) == set(TERMS)
    for entry in law["terms"].values():
        assert {"coefficient", "interval", "z", "lr_p"} <= set(entry)
    assert set(law["ratios"]) == {"mu_perp/mu_r", "mu_t/mu_r"}
    assert "selected" in law["chi2_per_dof"] and law["particles"]
    assert "paper" in (out / "equations.txt").read_text()
    assert (out / "law.png").stat().st_size > 0
    # an existing output is not replaced without --force
    assert run_cli("fit-sindy", "--tracks", str(null_dir), "--out", str(out)) == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tracks", "{missing}"], "not a directory"),
        (["--tracks", "{null}", "--data", "{null}"], "--data and --tracks"),
        (["--tracks", "{null}", "--noise", "0.1"], "--noise does not apply"),
        ([], "give --data"),
    ],
)
def test_cli_bad_input_is_one_line(
    args: list[str],
    message: str,
    null_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "law"
    filled = [a.format(missing=tmp_path / "nope", null=null_dir) for a in args]
    assert run_cli("fit-sindy", *filled, "--out", str(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_settings_refuse_unknown_candidates() -> None:
    with pytest.raises(InputError, match="candidates"):
        MomentLawSettings(candidates=("rolling",))
    with pytest.raises(InputError, match="correction"):
        MomentLawSettings(correction="none")
    assert MomentLawSettings().threshold(0) == pytest.approx(0.05 / 4)
    assert MomentLawSettings(correction="bonferroni").threshold(3) == pytest.approx(0.05 / 4)
