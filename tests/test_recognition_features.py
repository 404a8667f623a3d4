"""Calibration-free body features (issue 15, item 3): what they must not see — a turn of
the sensor about its vertical, a constant offset, a few-percent gain — checked on real
synthetic windows, and the body model file naming the feature set it was trained on."""

import numpy as np
import pytest

from actimap.host.errors import InputError
from actimap.host.recognition.body import BodyModel
from actimap.host.recognition.features import (body_features, invariant_body_features,
                                               sliding_windows)
from actimap.tools.recognition_data import record_subject, rotation_matrix


@pytest.fixture(scope="module")
def windows():
    rec = record_subject(1000, steps=3, duration_s=(20.0, 25.0))
    return {loc: sliding_windows(rec.accel[loc], 20, 5) for loc in ("waist", "thigh")}


def invariant(accel):
    return invariant_body_features(body_features(accel))


@pytest.mark.parametrize("loc", ["waist", "thigh"])
def test_a_turn_about_the_vertical_changes_nothing(windows, loc):
    a = windows[loc]
    turned = a @ rotation_matrix(0.0, 0.0, np.radians(73.0)).T
    np.testing.assert_allclose(invariant(turned), invariant(a), atol=1e-9)
    assert np.abs(body_features(turned) - body_features(a)).max() > 0.5   # raw ones move


@pytest.mark.parametrize("loc", ["waist", "thigh"])
def test_offset_and_gain_leave_movement_exact_and_posture_close(windows, loc):
    a = windows[loc]
    base = invariant(a)
    offset = invariant(a + np.array([0.25, -0.3, 0.2]))        # m/s², about 3 % of g
    # Variances and the drift do not see a constant offset at all.
    np.testing.assert_allclose(offset[:, 1:3], base[:, 1:3], atol=1e-9)
    np.testing.assert_allclose(offset[:, 4], base[:, 4], atol=1e-9)
    np.testing.assert_allclose(offset[:, 6], base[:, 6], atol=1e-9)
    # The posture (cosine of the tilt) moves by a couple of degrees at most.
    assert np.abs(offset[:, 0] - base[:, 0]).max() < 0.05
    gain = invariant(a * np.array([1.04, 0.98, 1.05]))         # per-axis gain errors
    assert np.abs(gain[:, 0] - base[:, 0]).max() < 0.05
    # log10 variances along the axes shift by 2 log10(gain) (< 0.05: still and moving
    # are decades apart); the magnitude's in most windows too (unequal gains make a
    # turning sensor's |a| wobble, so a transition's can grow more).
    assert np.abs(gain[:, 1:3] - base[:, 1:3]).max() < 0.05
    assert np.median(np.abs(gain[:, 3] - base[:, 3])) < 0.05
    assert np.abs(gain[:, 4] - base[:, 4]).max() < 0.06 * np.abs(base[:, 4]).max()


def test_the_body_file_names_its_features(tmp_path):
    model = BodyModel.load()
    assert model.features == "raw" and "features" not in model.meta   # shipped: raw
    model.meta["features"] = "invariant"
    model.save(tmp_path / "body.npz")
    assert BodyModel.load(tmp_path / "body.npz").features == "invariant"
    model.meta["features"] = "wavelets"
    model.save(tmp_path / "bad.npz")
    with pytest.raises(InputError, match="body features 'wavelets' unknown"):
        BodyModel.load(tmp_path / "bad.npz")
