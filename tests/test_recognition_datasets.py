"""Real recordings (issue 6): the thresholds checked on data no one here made, read from
installed PyPI packages (aeon's BasicMotions and Daphnet, seglearn's watch)."""

import numpy as np
import pytest

from actimap.host.recognition.gesture import GestureModel
from actimap.host.recognition.hmm import baum_welch
from actimap.tools import datasets

pytest.importorskip("aeon")


def test_basic_motions_retrained_body_stage():
    result = datasets.check_basic_motions()
    assert result["series"] == 40
    assert result["accuracy"]["body"] >= datasets.THRESHOLDS["basicmotions"]


def test_daphnet_walk_is_walking_for_the_shipped_synthetic_model():
    result = datasets.check_daphnet()
    assert result["windows"] > 300          # about 90 s of walking after the quiet start
    assert result["accuracy"]["body"] >= datasets.THRESHOLDS["daphnet"]


def test_watch_gesture_hmm_path_leave_subjects_out():
    pytest.importorskip("seglearn")
    result = datasets.check_watch()
    assert result["accuracy"]["gesture"] >= datasets.THRESHOLDS["watch"]


@pytest.fixture(scope="module")
def small_watch_model():
    """A frame-quantising model fitted on two series of each exercise (quick, not good)."""
    pytest.importorskip("seglearn")
    series, labels, _, names = datasets.load_watch()
    by_class = [[series[i] for i in np.flatnonzero(labels == c)[:2]] for c in range(len(names))]
    model = datasets.fit_watch_models(by_class, names, 16, 3, 8, seed=0)
    return model, series


def test_the_checks_baum_welch_is_hmmlearns_on_watch_symbols(small_watch_model):
    from hmmlearn.hmm import CategoricalHMM
    model, series = small_watch_model
    symbols = model.symbols(series[0])
    chunks = np.stack([symbols[s:s + 40] for s in range(0, len(symbols) - 40, 40)])
    rng = np.random.default_rng(3)
    start, trans = rng.dirichlet(np.ones(3)), rng.dirichlet(np.ones(3), 3)
    emit = rng.dirichlet(np.ones(16), 3)
    ref = CategoricalHMM(3, n_iter=5, tol=-np.inf, init_params="", params="ste", n_features=16)
    ref.startprob_, ref.transmat_, ref.emissionprob_ = start, trans, emit
    ref.fit(chunks.reshape(-1, 1), [chunks.shape[1]] * len(chunks))
    ours = baum_welch(chunks, start, trans, emit, n_iter=5, tol=-np.inf)
    for got, want in zip(ours, (ref.startprob_, ref.transmat_, ref.emissionprob_)):
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_a_frame_model_keeps_its_frames_through_a_file(small_watch_model, tmp_path):
    fitted, series = small_watch_model
    # Saving needs a spotter; the shipped one serves (recognition here does not use it).
    model = GestureModel(GestureModel.load().spotter, fitted.codebook, fitted.hmms,
                         fitted.classes, frame_samples=fitted.frame_samples)
    path = tmp_path / "gesture.npz"
    model.save(path)
    again = GestureModel.load(path)
    assert again.frame_samples == 8
    for q in series[:5]:
        assert again.classify_segment(q, 20, 5)[1].tolist() == \
            model.classify_segment(q, 20, 5)[1].tolist()
