"""Model files: the shipped ones load by default and are package data; bad files are one
clear error naming the file; ``actimap train`` and ``actimap evaluate`` work end to end."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from actimap.host.errors import InputError
from actimap.host.recognition import modelfile
from actimap.host.recognition.body import BodyModel
from actimap.host.recognition.daily import DailyModel
from actimap.host.recognition.gesture import GestureModel
from actimap.host.recognition.vocabulary import GESTURES
from actimap.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_shipped_models_load_and_are_package_data():
    body, gesture, daily = BodyModel.load(), GestureModel.load(), DailyModel.load()
    assert body.fusion.classes == BODY_ACTIVITIES
    assert gesture.classes == GESTURES
    assert daily.classes == DAILY_ACTIVITIES
    for m in (body, gesture, daily):
        assert m.meta["format_version"] == modelfile.FORMAT_VERSION
        assert m.meta["model_version"] >= 1
        assert m.meta["train_seeds"][1] < 90000   # evaluation seeds stay unseen
    # setuptools ships *.npz of every package; the folder must be a package for that.
    assert os.path.exists(os.path.join(modelfile.MODEL_DIR, "__init__.py"))
    with open(os.path.join(REPO, "pyproject.toml")) as f:
        assert '"*.npz"' in f.read()


def test_round_trip_preserves_the_model(tmp_path):
    body = BodyModel.load()
    path = tmp_path / "body.npz"
    body.save(path)
    again = BodyModel.load(path)
    x = np.random.default_rng(0).normal(size=(5, 11))
    np.testing.assert_array_equal(again.posterior(x, x), body.posterior(x, x))
    np.testing.assert_array_equal(again.trans, body.trans)


@pytest.mark.parametrize("content, message", [
    (None, "not found"),
    (b"this is not a zip file", "not a readable model file"),
])
def test_unreadable_files_name_the_file(tmp_path, content, message):
    path = tmp_path / "body.npz"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(InputError, match=message) as err:
        BodyModel.load(path)
    assert str(path) in str(err.value)


def test_wrong_kind_and_newer_format_are_refused(tmp_path):
    path = tmp_path / "m.npz"
    modelfile.save(path, "gesture", {"x": np.zeros(2)}, {})
    with pytest.raises(InputError, match="expected 'body'"):
        BodyModel.load(path)
    arrays, meta = modelfile.load(path, "gesture")
    np.savez(path, __meta__=np.array(json.dumps(dict(meta, format_version=99))), **arrays)
    with pytest.raises(InputError, match="format 99"):
        GestureModel.load(path)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "actimap.host.cli", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=300)


def test_train_then_evaluate_from_the_command_line(tmp_path):
    out = tmp_path / "models"
    # One re-mounted copy per subject (the default is two): the body still needs one to
    # be right on the evaluation's mountings (none: 0.46), and training takes 22 s of CPU
    # instead of 56 s.
    done = run_cli("train", "--subjects", "2", "--steps", "9", "--augment", "1",
                   "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert sorted(os.listdir(out)) == ["body.npz", "daily.npz", "gesture.npz"]
    done = run_cli("evaluate", "--subjects", "1", "--models", str(out), "--json",
                   "--plot", str(tmp_path / "fig8.png"))
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert set(result["accuracy"]) == {"body", "gesture", "daily"}
    assert result["bodies"] == "tidy"
    coarse = result["coarse"]       # body decisions scored as still / transition / moving
    assert set(coarse["recall"]) <= {"zero_displacement", "transitional", "strong_displacement"}
    assert coarse["balanced_accuracy"] == pytest.approx(np.mean(list(coarse["recall"].values())))
    assert coarse["accuracy"] >= result["accuracy"]["body"]   # coarser classes, fewer errors
    assert result["activities"] == list(DAILY_ACTIVITIES)
    confusion = np.array(result["confusion"])
    assert confusion.shape == (9, 9)
    np.testing.assert_allclose(confusion.sum(axis=0), 1.0, atol=1e-3)   # columns: P(.|A)
    assert result["accuracy"]["body"] > 0.8   # even two training subjects get the body right
    with open(tmp_path / "fig8.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_bad_arguments_exit_2():
    done = run_cli("evaluate", "--subjects", "0")
    assert done.returncode == 2
    assert "--subjects" in done.stderr
    done = run_cli("evaluate", "--dataset", "daphnet", "--bodies", "real")
    assert done.returncode == 2
    assert "--bodies" in done.stderr and len(done.stderr.strip().splitlines()) == 1
