"""The public Python API: the README's tour script, re-labelling, the typed manifest, and
options that must never be silently ignored."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli

import mqr_discover
import reference_model
from mqr_discover import PRESETS, Dataset, load_dataset, simulate_campaign
from mqr_discover._dataset import read_manifest
from reference_model import (
    CampaignDesign,
    InitialConditions,
    Label,
    RollerParameters,
    SimulationSettings,
    simulate,
)


def test_every_public_name_resolves():
    for module in (mqr_discover, reference_model):
        for name in module.__all__:
            assert getattr(module, name) is not None, name


def test_public_api_tour(tmp_path):
    tour = runpy.run_path(str(ROOT / "examples" / "public_api.py"))
    error = tour["sindy_tour"](tmp_path)
    assert error <= 1e-3  # noise-free recovery integrates like the simulator
    # A few of the 100 fresh rollers lie outside the moments the 3,000 training rollers span.
    with pytest.warns(UserWarning, match="outside the training range"):
        p = tour["anomaly_tour"](tmp_path)
    assert p.shape == (100,) and np.all((p >= 0) & (p <= 1))


@pytest.fixture(scope="module")
def small_paper_like() -> Dataset:
    preset = PRESETS["paper"].with_overrides(
        frequencies_hz=(1.5, 2.0), n_per_frequency=1500, keep_per_frequency=0
    )
    return simulate_campaign(preset, seed=4)


def test_relabel_equals_a_fresh_campaign_roller_for_roller(small_paper_like):
    relabelled = small_paper_like.relabel(0.05)
    preset = PRESETS["paper"].with_overrides(
        frequencies_hz=(1.5, 2.0),
        n_per_frequency=1500,
        keep_per_frequency=0,
        label_threshold_deg=0.05,
    )
    fresh = simulate_campaign(preset, seed=4)
    assert relabelled.rollers["label"].tolist() == fresh.rollers["label"].tolist()
    assert relabelled.manifest.counts == fresh.manifest.counts
    assert relabelled.settings.label_threshold_deg == 0.05
    # A larger threshold can only turn labels straight; here it does change some.
    before = small_paper_like.rollers["label"].to_numpy()
    after = relabelled.rollers["label"].to_numpy()
    changed = before != after
    assert changed.any() and set(after[changed]) == {"straight"}


def test_relabel_command_writes_a_new_dataset(small_paper_like, tmp_path, capsys):
    data = small_paper_like.save(tmp_path / "d")
    out = tmp_path / "r"
    assert (
        run_cli("relabel", "--data", str(data), "--label-threshold-deg", "0.05", "--out", str(out))
        == 0
    )
    again = load_dataset(out)
    assert again.manifest.provenance.derived_from == str(data)
    assert (
        again.rollers["label"].tolist() == small_paper_like.relabel(0.05).rollers["label"].tolist()
    )
    printed = capsys.readouterr().out
    assert f"{(again.rollers['label'] == 'anomalous').sum()}" in printed
    # The input is never the output.
    assert (
        run_cli(
            "relabel",
            "--data",
            str(data),
            "--label-threshold-deg",
            "0.1",
            "--out",
            str(data),
            "--force",
        )
        == 2
    )
    assert load_dataset(data).settings.label_threshold_deg == 0.01


def test_manifest_round_trips_the_typed_objects(small_paper_like, tmp_path):
    path = small_paper_like.save(tmp_path / "d")
    manifest = read_manifest(path)
    assert manifest.params == small_paper_like.params
    assert manifest.settings == small_paper_like.settings
    assert manifest.design == small_paper_like.design
    assert manifest.counts == small_paper_like.manifest.counts
    assert sum(manifest.counts.values()) == manifest.n_rollers == 3000
    env = manifest.environment
    for name in ("numpy", "scipy", "numba", "pandas", "pysindy", "scikit-learn", "platform"):
        assert env.get(name), name


def _manifest_variants(good: dict) -> list[tuple[object, str]]:
    no_params = {k: v for k, v in good.items() if k != "parameters"}
    return [
        ([], "JSON object"),
        ({}, "schema_version"),
        ({**good, "schema_version": 99}, "schema_version 99 is not supported"),
        (no_params, "'parameters'"),
        ({**good, "dt_s": "0.005"}, "'dt_s' must be a number"),
        ({**good, "parameters": {**good["parameters"], "mu_r": -1}}, "mu_r"),
        ({**good, "scheme": "euler"}, "scheme"),
        ({**good, "counts": {"regular": 1}}, "counts"),
    ]


def test_malformed_manifests_are_one_clear_error(small_paper_like, tmp_path, capsys):
    path = small_paper_like.save(tmp_path / "d")
    good = json.loads((path / "manifest.json").read_text())
    for k, (content, needle) in enumerate(_manifest_variants(good)):
        (path / "manifest.json").write_text(json.dumps(content))
        with pytest.raises(ValueError, match=needle):
            load_dataset(path)
        out = tmp_path / f"out{k}"
        assert run_cli("predict-anomaly", "--data", str(path), "--out", str(out)) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and needle.split()[0].strip("'") in err
        assert not out.exists()


def test_a_field_is_never_silently_ignored(tmp_path, capsys):
    initial = CampaignDesign(frequencies_hz=(1.0,), n_per_frequency=5).sample(0)
    with pytest.raises(ValueError, match="field"):
        simulate(initial, RollerParameters(field_T=6e-3), SimulationSettings(duration_s=0.1))
    # A field in the parameters is honoured where the rollers take it from there.
    at6 = InitialConditions.from_arrays(
        frequency_hz=1.0,
        m0_Am2=[[1e-12, 0, 0]],
        v0_um_s=50,
        psi_deg=0,
        params=RollerParameters(field_T=6e-3),
    )
    assert at6.field_mT[0] == 6.0
    csv = tmp_path / "ic.csv"
    pd.DataFrame(
        {
            "frequency_hz": [1.0, 2.0],
            "m0_x_Am2": [1e-12, 2e-12],
            "m0_y_Am2": [0.0, 0.0],
            "m0_z_Am2": [5e-12, -5e-12],
            "v0_um_s": [80.0, 120.0],
            "psi_deg": [0.0, 90.0],
        }
    ).to_csv(csv, index=False)
    base = ("generate", "--initial-conditions", str(csv), "--duration", "1", "--quiet")
    assert run_cli(*base, "--field-mT", "6", "--out", str(tmp_path / "a")) == 0
    assert load_dataset(tmp_path / "a").rollers["field_mT"].tolist() == [6.0, 6.0]
    for option in (
        ["--frequencies", "1"],
        ["--n-per-frequency", "3"],
        ["--seed", "4"],
        ["--field-mT", "6,11"],
    ):
        capsys.readouterr()
        assert run_cli(*base, *option, "--out", str(tmp_path / "b")) == 2, option
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
        assert not (tmp_path / "b").exists()
    pd.read_csv(csv).assign(field_mT=11.2).to_csv(csv, index=False)
    assert run_cli(*base, "--field-mT", "6", "--out", str(tmp_path / "c")) == 2
    assert "field" in capsys.readouterr().err


def test_label_threshold_option_of_generate(tmp_path):
    args = (
        "generate",
        "--preset",
        "quick",
        "--frequencies",
        "2",
        "--n-per-frequency",
        "300",
        "--quiet",
        "--keep-trajectories",
        "0",
    )
    assert run_cli(*args, "--out", str(tmp_path / "a")) == 0
    assert run_cli(*args, "--label-threshold-deg", "0.05", "--out", str(tmp_path / "b")) == 0
    a, b = load_dataset(tmp_path / "a"), load_dataset(tmp_path / "b")
    assert b.settings.label_threshold_deg == 0.05
    theta = a.rollers["mean_turning_deg"].to_numpy()
    np.testing.assert_array_equal(theta, b.rollers["mean_turning_deg"].to_numpy())
    expected = np.where(theta > 0.05, "anomalous", np.where(theta < -0.05, "regular", "straight"))
    assert b.rollers["label"].tolist() == expected.tolist()
    assert Label.ANOMALOUS.text == "anomalous"


def test_saving_a_result_never_replaces_its_input(small_paper_like, tmp_path):
    from mqr_discover import train_anomaly_model
    from mqr_discover.anomaly import AnomalySettings

    path = small_paper_like.save(tmp_path / "d")
    fit = train_anomaly_model(load_dataset(path), settings=AnomalySettings(n_estimators=20))
    with pytest.raises(ValueError, match="input"):
        fit.save(path, force=True, figures=False)
    assert load_dataset(path).manifest.n_rollers == 3000


ROOT = Path(__file__).resolve().parents[1]
#: Every package that declares its public names in a stub and loads them lazily.
LAZY_PACKAGES = sorted(
    ".".join(p.parent.relative_to(ROOT).parts)
    for p in (
        *ROOT.glob("reference_model/__init__.pyi"),
        *ROOT.glob("mqr_discover/**/__init__.pyi"),
    )
)


@pytest.mark.parametrize("name", LAZY_PACKAGES)
def test_every_lazily_loaded_public_name_resolves(name):
    """Each name a package's stub declares (``__init__.pyi``) is importable and documented."""
    import importlib
    import inspect

    package = importlib.import_module(name)
    for attr in package.__all__:
        value = getattr(package, attr)
        if inspect.isfunction(value) or inspect.isclass(value):
            assert value.__doc__, f"{name}.{attr} has no docstring"


def test_the_command_line_starts_without_the_heavy_libraries():
    """``mqr-discover --help`` imports neither Numba, pandas, SciPy, scikit-learn, pysindy,
    dask nor matplotlib (their import is most of a command's start-up)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from mqr_discover.cli import cli\n"
        "heavy = {'numba', 'pandas', 'scipy', 'sklearn', 'pysindy', 'dask', 'matplotlib',"
        " 'pyarrow'}\n"
        "print(sorted(heavy & {m.split('.')[0] for m in sys.modules}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
