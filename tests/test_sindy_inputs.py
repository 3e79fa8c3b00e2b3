"""``fit-sindy`` on data it did not make: inputs refused in one line, positions-only data,
a manifest without mobilities, the truth check, the data guards (docs/sindy.md)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import FEW_RESAMPLES, run_cli
from malformed import without_digests
from sindy_independent import write_independent_dataset

from mqr_discover import PRESETS, generate
from mqr_discover.sindy import SindySettings, fit_sindy
from mqr_discover.sindy._metrics import support_scores
from mqr_discover.sindy._run import truth_matrix
from mqr_discover.sindy._truth import true_equations
from reference_model import InputError, RollerParameters

UNEQUAL = {"mu_r": 3e13, "mu_perp": 8e13, "mu_t": 4e13}
#: The fits here are about the inputs, the claim and the warnings, not about the bootstrap.
FEW = SindySettings(n_bootstrap=FEW_RESAMPLES, n_bootstrap_estimate=FEW_RESAMPLES)


#: What a minimal manifest leaves out (docs/file-format.md): the design and the summaries.
SUMMARIES = (
    "design",
    "seed",
    "n_per_frequency",
    "n_rollers",
    "counts",
    "counts_per_frequency",
    "frequencies_hz",
    "fields_mT",
    "n_trajectories",
)


def _corrupt(src: Path, dst: Path, table: str, change) -> Path:
    shutil.copytree(src, dst)
    frame = pd.read_parquet(dst / table)
    frame = change(frame)
    frame.to_parquet(dst / table, index=False)
    without_digests(dst)  # data from elsewhere: checked on its content
    if table == "rollers.parquet":  # past the checks of every reader: a minimal manifest
        manifest = json.loads((dst / "manifest.json").read_text())
        for key in SUMMARIES:
            manifest.pop(key, None)
        (dst / "manifest.json").write_text(json.dumps(manifest))
    return dst


def _first(frame: pd.DataFrame) -> pd.Series:
    return frame["roller_id"] == frame["roller_id"].min()


def _pam2(f: pd.DataFrame) -> pd.DataFrame:
    f[["mx_Am2", "my_Am2", "mz_Am2"]] *= 1e12
    return f


def _two_pi(f: pd.DataFrame) -> pd.DataFrame:
    f[["dBx_mT_s", "dBy_mT_s"]] /= 2 * math.pi
    return f


def _milliseconds(f: pd.DataFrame) -> pd.DataFrame:
    f["t_s"] *= 1e3
    return f


def _growing_moment(f: pd.DataFrame) -> pd.DataFrame:
    sel = _first(f)
    grow = 1.0 + f.loc[sel, "t_s"].to_numpy()
    for c in ("mx_Am2", "my_Am2", "mz_Am2"):
        f.loc[sel, c] *= grow
    return f


def _metres_per_second(f: pd.DataFrame) -> pd.DataFrame:
    f[["vx_um_s", "vy_um_s"]] *= 1e-6
    return f


def _other_frequency(f: pd.DataFrame) -> pd.DataFrame:
    f.loc[_first(f), "frequency_hz"] = 2.0
    return f


def _missing_roller(f: pd.DataFrame) -> pd.DataFrame:
    return f[~_first(f)]


def _constant_velocity(f: pd.DataFrame) -> pd.DataFrame:  # passed every check, ran a full fit
    return f.assign(vx_um_s=50.0, vy_um_s=50.0)


def _frozen_roller(f: pd.DataFrame) -> pd.DataFrame:
    first = f["roller_id"] == f["roller_id"].iloc[0]
    cols = ["vx_um_s", "vy_um_s", "mx_Am2", "my_Am2", "mz_Am2"]
    out = f.copy()
    out.loc[first, cols] = f.loc[first, cols].iloc[0].to_numpy()
    return out


def _huge_field(f: pd.DataFrame) -> pd.DataFrame:  # overflowed with a warning line first
    return f.assign(Bx_mT=f["Bx_mT"] * 1e300, By_mT=f["By_mT"] * 1e300)


@pytest.mark.parametrize(
    ("table", "change", "words"),
    [
        ("trajectories.parquet", _pam2, ["mx_Am2", "pA m^2"]),
        ("trajectories.parquet", _two_pi, ["dBx_mT_s", "2 pi"]),
        ("trajectories.parquet", _milliseconds, ["t_s", "milliseconds"]),
        ("trajectories.parquet", _growing_moment, ["|m|", "mx_Am2"]),
        ("trajectories.parquet", _metres_per_second, ["vx_um_s", "um/s"]),
        ("rollers.parquet", _other_frequency, ["frequency_hz", "turn at"]),
        ("rollers.parquet", _missing_roller, ["no row in rollers.parquet"]),
        ("trajectories.parquet", _huge_field, ["Bx_mT, By_mT have magnitude inf"]),
        ("trajectories.parquet", _constant_velocity, ["vx_um_s, vy_um_s constant", "50"]),
        ("trajectories.parquet", _frozen_roller, ["are all constant"]),
    ],
)
def test_inputs_that_were_fitted_silently_and_wrongly_are_refused_in_one_line(
    tiny_sindy_dataset, tmp_path, capsys, table, change, words
):
    data = _corrupt(tiny_sindy_dataset, tmp_path / "bad", table, change)
    out = tmp_path / "fit"
    assert run_cli("fit-sindy", "--data", str(data), "--out", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "roller" in err, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def test_the_untouched_data_pass_every_check(tiny_sindy_dataset):
    fit = fit_sindy(tiny_sindy_dataset, settings=FEW)  # the control of the test above
    assert fit.metrics["support_f1"] == 1.0


def test_positions_only_data_point_to_tracks_infer_and_calibrate(tmp_path, capsys):
    d = tmp_path / "tracks-out"
    d.mkdir()
    pd.DataFrame({"particle": [1], "x_um": [0.0]}).to_parquet(d / "tracks.parquet")
    (d / "manifest.json").write_text(json.dumps({"kind": "mqr-discover tracks"}))
    assert run_cli("fit-sindy", "--data", str(d), "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert "tracks --infer" in err and "calibrate --tracks" in err and "moment" in err


@pytest.fixture(scope="module")
def independent(tmp_path_factory) -> Path:
    """Small independent data (solve_ivp), unequal mobilities, a manifest stating none."""
    out = tmp_path_factory.mktemp("ind") / "data"
    return write_independent_dataset(
        out,
        seed=11,
        n_per_block=2,
        duration_s=1.0,
        frequencies_hz=(0.86, 1.5, 2.75),
        fields_mT=(6.0, 11.2, 16.0),
        **UNEQUAL,
    )


def test_a_manifest_without_mobilities_is_fitted_unscored_and_the_mobilities_estimated(
    independent, tmp_path, capsys
):
    out = tmp_path / "fit"
    assert run_cli("fit-sindy", "--data", str(independent), "--out", str(out)) == 0
    printed = capsys.readouterr().out
    assert "not scored" in printed and "mu_perp" in printed
    report = json.loads((out / "sindy.json").read_text())
    assert report["truth"] is None and report["truth_check"] is None
    est = report["estimated_parameters"]
    for name, value in UNEQUAL.items():  # noise-free: the integrators agree to ~1e-8
        assert est[name]["value"] == pytest.approx(value, rel=1e-3), name
        lo, hi = est[name]["interval_95"]
        assert lo <= est[name]["value"] <= hi
    # The support, scored here against the values the data were made with.
    _names, truth = truth_matrix(
        true_equations(RollerParameters(**UNEQUAL)), report["feature_names"]
    )
    coef = np.array([report["coefficients"][eq] for eq in ("vx", "vy", "mx", "my", "mz")])
    assert support_scores(coef, truth[:, : coef.shape[1]])["support_f1"] == 1.0
    assert sum(len(v) for v in true_equations(RollerParameters(**UNEQUAL)).values()) == 20


def test_a_wrong_claim_is_inconsistent_and_a_right_one_consistent(independent, tmp_path):
    manifest = json.loads((independent / "manifest.json").read_text())
    verdicts = {}
    for label, claim in (("right", UNEQUAL), ("wrong", dict.fromkeys(UNEQUAL, 5e13))):
        d = tmp_path / label
        shutil.copytree(independent, d)
        manifest["parameters"].update(claim)
        (d / "manifest.json").write_text(json.dumps(manifest))
        fit = fit_sindy(d, settings=FEW)
        assert fit.truth_check is not None
        verdicts[label] = fit.truth_check["consistent"]
        if label == "wrong":
            assert "INCONSISTENT" in fit.summary()
            # The good fit is said to be good for the data: its own estimate is right.
            assert fit.estimated.value["mu_perp"] == pytest.approx(8e13, rel=1e-3)
    assert verdicts == {"right": True, "wrong": False}
    fit = fit_sindy(tmp_path / "wrong", truth="none", settings=FEW)  # ignores the claim
    assert fit.truth_check is None and fit.truth is None


def test_partly_stated_mobilities_and_a_null_radius_are_refused(independent, tmp_path):
    for change, words in (({"mu_r": 5e13}, "state all three"), ({"radius_m": None}, "radius")):
        d = tmp_path / words.replace(" ", "_")
        shutil.copytree(independent, d)
        manifest = json.loads((d / "manifest.json").read_text())
        manifest["parameters"].update(change)
        (d / "manifest.json").write_text(json.dumps(manifest))
        with pytest.raises(InputError, match=words):
            fit_sindy(d)


def test_one_roller_per_block_and_coarse_sampling_are_warned_about(tmp_path):
    preset = PRESETS["sindy"].with_overrides(
        n_per_frequency=1, keep_per_frequency=1, duration_s=1.0, trajectory_interval_s=0.05
    )
    generate(tmp_path / "d", preset, seed=5)
    fit = fit_sindy(tmp_path / "d", settings=FEW)
    text = " ".join(fit.warnings)
    assert "fewer than 2 trajectories" in text
    assert "samples per period" in text  # 2.75 Hz at 50 ms: 7.3 samples per period
    assert fit.model.window_ is not None and fit.model.window_.samples_per_window >= 9
    assert fit.to_dict()["warnings"] == fit.warnings
    assert "warning:" in fit.summary()


@pytest.mark.parametrize(
    "option", [["--noise", "1e300"], ["--noise", "10.5"], ["--noise-sweep", "0,1e300"]]
)
def test_a_noise_beyond_the_bound_is_refused_before_fitting(
    tiny_sindy_dataset, tmp_path, capsys, option
):
    """--noise 1e300 overflowed the library into a LinAlgError (an internal error)."""
    out = tmp_path / "fit"
    assert run_cli("fit-sindy", "--data", str(tiny_sindy_dataset), *option, "--out", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "[0, 10]" in err, err
    assert not out.exists()
