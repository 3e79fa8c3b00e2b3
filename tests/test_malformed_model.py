"""Hostile model files: crafted trees, a NaN threshold, a zip bomb, incomplete bundles.

Each crafted file is built here from a valid tiny model (three trees over the six features,
thresholded as training does), changing one thing, and saved with the normal writer, so that
it holds only trusted types.
"""

from __future__ import annotations

import copy
import math
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run
from malformed import ROOT, assert_one_line_error, snapshot
from sklearn.model_selection import FixedThresholdClassifier

from mqr_discover._dataset import new_manifest
from mqr_discover.anomaly._model import AnomalyForest, forest_of, with_threshold
from mqr_discover.anomaly._model_file import load_model, save_model
from mqr_discover.features import FEATURES
from reference_model import RollerParameters, SimulationSettings

NAMES = [f.name for f in FEATURES]
MANIFEST = new_manifest(
    RollerParameters(),
    SimulationSettings(),
    [
        {
            "field_mT": 11.2,
            "frequency_hz": 1.0,
            "regular": 1,
            "anomalous": 1,
            "straight": 0,
            "total": 2,
            "anomalous_pct": 50.0,
        }
    ],
    n_rollers=2,
).to_dict()


@pytest.fixture(scope="module")
def valid() -> FixedThresholdClassifier:
    rng = np.random.default_rng(0)
    X = pd.DataFrame(rng.uniform(0, 100, size=(400, 6)), columns=NAMES)
    y = (X["v0_um_s"] > 70).astype(int)
    forest = AnomalyForest(n_estimators=3, random_state=0).fit(X, y)
    return with_threshold(forest, X, y, 0.4)


def write_model(path: Path, estimator: FixedThresholdClassifier, **changes: Any) -> Path:
    bundle: dict[str, Any] = {
        "training_manifest": MANIFEST,
        "features": NAMES,
        "training_domain": {n: [0.0, 100.0] for n in [*NAMES, "field_mT"]},
    }
    bundle.update(changes)
    save_model(path, estimator, **bundle)
    return path


@pytest.fixture(scope="module")
def rollers_csv(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ic") / "rollers.csv"
    pd.DataFrame(
        {
            "frequency_hz": [0.5, 1.5, 2.0],
            "m0_x_Am2": [1e-11, -2e-11, 5e-12],
            "m0_y_Am2": [0.0, 1e-11, 2e-12],
            "m0_z_Am2": [1e-12, 0.0, -1e-11],
            "v0_um_s": [50.0, 80.0, 150.0],
            "psi_deg": [0.0, 90.0, 200.0],
        }
    ).to_csv(path, index=False)
    return path


def crafted_tree(valid: FixedThresholdClassifier, change: str) -> FixedThresholdClassifier:
    """A copy whose first tree has one node array entry changed (``change`` names which)."""
    est = copy.deepcopy(valid)
    tree = forest_of(est).forest_.estimators_[0].tree_
    state = tree.__getstate__()
    nodes = state["nodes"].copy()
    values = state["values"].copy()
    assert nodes["left_child"][0] > 0  # the root is an internal node
    if change == "feature 10^6":
        nodes["feature"][0] = 10**6
    elif change == "child 10^8":
        nodes["left_child"][0] = 10**8
    elif change == "child -10^8":
        nodes["right_child"][0] = -(10**8)
    elif change == "left child is itself":
        nodes["left_child"][0] = 0
    elif change == "child before its parent":
        inner = int(nodes["left_child"][0])
        if nodes["left_child"][inner] == -1:
            inner = int(nodes["right_child"][0])
        nodes["right_child"][inner] = 0
    elif change == "NaN threshold":
        nodes["threshold"][0] = math.nan
    elif change == "infinite leaf value":
        leaf = int(np.flatnonzero(nodes["left_child"] == -1)[0])
        values[leaf, 0, 0] = math.inf
    state.update(nodes=nodes, values=values)
    tree.__setstate__(state)
    return est


def predict(model: Path, rollers: Path, out: Path) -> int:
    return run(
        "predict-anomaly",
        "--model",
        str(model),
        "--initial-conditions",
        str(rollers),
        "--out",
        str(out),
    )


def test_the_valid_model_predicts(valid, rollers_csv, tmp_path, capsys):
    model = write_model(tmp_path / "model.skops", valid)
    assert predict(model, rollers_csv, tmp_path / "p.csv") == 0
    assert len(pd.read_csv(tmp_path / "p.csv")) == 3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("feature 10^6", "splits on feature 1000000"),
        ("child -10^8", "has child -100000000"),
        ("child before its parent", "has child 0"),
        ("NaN threshold", "non-finite split threshold"),
        ("infinite leaf value", "leaf value"),
    ],
)
def test_crafted_trees_are_refused_before_prediction(
    change, message, valid, rollers_csv, tmp_path, capsys
):
    model = write_model(tmp_path / "model.skops", crafted_tree(valid, change))
    before = snapshot(tmp_path)
    assert predict(model, rollers_csv, tmp_path / "p.csv") == 2
    assert_one_line_error(capsys.readouterr().err, "tree 0", message)
    assert snapshot(tmp_path) == before


def test_trees_that_crashed_or_hung_the_process_are_refused(valid, rollers_csv, tmp_path):
    """Before the check: a segfault (exit 139) and an endless loop; now one line, exit 2.

    Both run in one child process (so that a crash or a hang cannot take the tests along)."""
    models = [
        write_model(tmp_path / f"model{k}.skops", crafted_tree(valid, change))
        for k, change in enumerate(("child 10^8", "left child is itself"))
    ]
    before = snapshot(tmp_path)
    code = (
        "import contextlib, io, sys\n"
        "from mqr_discover.cli import main\n"
        "for model in sys.argv[2:]:\n"
        "    err = io.StringIO()\n"
        "    with contextlib.redirect_stderr(err):\n"
        "        try:\n"
        "            main(['predict-anomaly', '--model', model, '--initial-conditions',\n"
        "                  sys.argv[1], '--out', model + '.csv'])\n"
        "            status = 0\n"
        "        except SystemExit as exc:\n"
        "            status = exc.code\n"
        "    print(status, err.getvalue().strip().replace('\\n', ' | '))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(rollers_csv), *map(str, models)],
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 2
    for line, message in zip(lines, ("has child 100000000", "has child 0"), strict=True):
        status, err = line.split(" ", 1)
        assert status == "2"
        assert_one_line_error(err, message)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(
    ("owner", "attribute", "value", "message"),
    [
        ("decision", "threshold", math.nan, "decision threshold nan"),
        ("decision", "threshold", 7.0, "decision threshold 7.0"),
        ("decision", "response_method", "decision_function", "predict_proba"),
        ("forest", "tree_weight_ratio_", np.array([1.0, math.nan, 1.0]), "tree_weight_ratio_"),
        ("forest", "n_features_in_", 5, "6 features"),
        ("forest", "classes_", np.array([0, 2]), "classes must be 0"),
    ],
)
def test_bad_decision_parameters_are_refused(
    owner, attribute, value, message, valid, rollers_csv, tmp_path, capsys
):
    est = copy.deepcopy(valid)
    setattr(est if owner == "decision" else forest_of(est), attribute, value)
    model = write_model(tmp_path / "model.skops", est)
    assert predict(model, rollers_csv, tmp_path / "p.csv") == 2
    assert_one_line_error(capsys.readouterr().err, message)
    assert not (tmp_path / "p.csv").exists()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"features": ["frequency_hz", "colour", *NAMES[2:]]}, "unknown feature(s) colour"),
        ({"features": NAMES[::-1]}, "feature names differ"),
        ({"features": NAMES[:5]}, "does not have the 5 features"),
        ({"training_domain": {"frequency_hz": [0, 1]}}, "training_domain['m0_norm_pAm2']"),
        ({"training_domain": {n: [1.0, math.nan] for n in [*NAMES, "field_mT"]}}, "finite"),
        (
            {"training_manifest": {k: v for k, v in MANIFEST.items() if k != "parameters"}},
            "parameters",
        ),
    ],
)
def test_inconsistent_bundles_are_refused(changes, message, valid, rollers_csv, tmp_path, capsys):
    model = write_model(tmp_path / "model.skops", valid, **changes)
    assert predict(model, rollers_csv, tmp_path / "p.csv") == 2
    assert_one_line_error(capsys.readouterr().err, message)
    assert not (tmp_path / "p.csv").exists()


def test_a_bundle_without_a_key_is_refused(valid, rollers_csv, tmp_path, capsys, monkeypatch):
    import skops.io as sio

    path = write_model(tmp_path / "model.skops", valid)
    bundle = sio.load(path, trusted=sio.get_untrusted_types(file=path))
    del bundle["training_domain"]
    sio.dump(bundle, path)
    assert predict(path, rollers_csv, tmp_path / "p.csv") == 2
    assert_one_line_error(capsys.readouterr().err, "lacks training_domain")


# --- zip bomb ------------------------------------------------------------------------------


def _zip(path: Path, entries: list[tuple[str, bytes, int, int]]) -> None:
    """Write a zip archive of raw-deflated entries ``(name, data, crc32, size)``."""
    local, central = bytearray(), bytearray()
    for name, data, crc, size in entries:
        offset = len(local)
        head = struct.pack(
            "<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 0, crc, len(data), size, len(name), 0
        )
        local += head + name.encode() + data
        central += struct.pack(
            "<IHHHHHHIIIHHHHHII",
            0x02014B50,
            20,
            20,
            0,
            8,
            0,
            0,
            crc,
            len(data),
            size,
            len(name),
            0,
            0,
            0,
            0,
            0,
            offset,
        )
        central += name.encode()
    end = struct.pack(
        "<IHHHHIIH", 0x06054B50, 0, 0, len(entries), len(entries), len(central), len(local), 0
    )
    path.write_bytes(bytes(local + central + end))


def zip_bomb(path: Path, valid_model: Path, unpacked: int = 1536 * 2**20) -> Path:
    """A valid model archive plus one entry of ``unpacked`` zero bytes (1.5 MB packed)."""
    chunk = 16 * 2**20
    packer = zlib.compressobj(9, zlib.DEFLATED, -15)
    # after a full flush the compressor starts afresh, so every chunk packs to the same bytes
    piece = packer.compress(bytes(chunk)) + packer.flush(zlib.Z_FULL_FLUSH)
    data = piece * (unpacked // chunk) + packer.flush()
    crc = 0
    zeros = bytes(chunk)
    for _ in range(unpacked // chunk):
        crc = zlib.crc32(zeros, crc)
    entries = []
    with zipfile.ZipFile(valid_model) as z:
        for info in z.infolist():
            raw = z.read(info)
            packed = zlib.compressobj(9, zlib.DEFLATED, -15)
            entries.append(
                (info.filename, packed.compress(raw) + packed.flush(), info.CRC, info.file_size)
            )
    entries.append(("0.npy", data, crc, unpacked))
    _zip(path, entries)
    return path


@pytest.fixture(scope="module")
def bomb(valid, tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("bomb")
    return zip_bomb(tmp / "bomb.skops", write_model(tmp / "model.skops", valid))


def test_zip_bomb_is_refused_before_anything_is_inflated(bomb, rollers_csv, tmp_path):
    """Refused from the zip directory alone: no archive entry is opened (counted by wrapping
    ``zipfile.ZipFile.open`` in a child process), and memory barely grows. How fast this is
    depends on the machine; it is not asserted."""
    assert 1.4e6 < bomb.stat().st_size < 1.7e6
    code = (
        "import resource, sys, zipfile\n"
        "opened = []\n"
        "_open = zipfile.ZipFile.open\n"
        "def counting_open(self, name, *args, **kwargs):\n"
        "    opened.append(name)\n"
        "    return _open(self, name, *args, **kwargs)\n"
        "zipfile.ZipFile.open = counting_open\n"
        "from mqr_discover.anomaly._model_file import load_model\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "try:\n"
        "    load_model(sys.argv[1])\n"
        "except ValueError as exc:\n"
        "    print(exc)\n"
        "print(len(opened))\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(bomb)],
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    message, n_opened, grown_kib = done.stdout.strip().splitlines()
    assert "would unpack to 1536 MiB" in message and "refusing" in message
    assert int(n_opened) == 0
    assert int(grown_kib) < 200 * 1024
    assert predict(bomb, rollers_csv, tmp_path / "p.csv") == 2
    assert not (tmp_path / "p.csv").exists()


def test_a_file_that_is_not_a_zip_is_refused(tmp_path, rollers_csv, capsys):
    fake = tmp_path / "model.skops"
    fake.write_bytes(b"PK\x03\x04 not really")
    assert predict(fake, rollers_csv, tmp_path / "p.csv") == 2
    assert_one_line_error(capsys.readouterr().err, "not a skops model file")


def test_load_model_checks_before_returning(valid, tmp_path):
    path = write_model(tmp_path / "model.skops", crafted_tree(valid, "feature 10^6"))
    with pytest.raises(ValueError, match="splits on feature"):
        load_model(path)


def test_an_unthresholded_forest_or_an_older_format_is_refused(
    valid, rollers_csv, tmp_path, capsys
):
    import skops.io as sio

    path = write_model(tmp_path / "model.skops", valid)
    bundle = sio.load(path, trusted=sio.get_untrusted_types(file=path))
    cases = [
        ({**bundle, "estimator": forest_of(valid)}, "not an mqr-discover anomaly model"),
        ({**bundle, "format_version": 1}, "model format version 1"),
    ]
    for k, (changed, message) in enumerate(cases):
        model = tmp_path / f"m{k}.skops"
        sio.dump(changed, model)
        assert predict(model, rollers_csv, tmp_path / "p.csv") == 2
        assert_one_line_error(capsys.readouterr().err, message)
        assert not (tmp_path / "p.csv").exists()
