"""The recogniser's numpy run-time pieces against the libraries that trained them.

hmmlearn is the oracle for the forward pass, Viterbi decoding and forward-backward
posteriors; scikit-learn for network inference and vector quantisation.
"""

import logging

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hmmlearn.hmm import CategoricalHMM
from sklearn.cluster import KMeans
from sklearn.linear_model import LogisticRegression
from sklearn.neural_network import MLPClassifier

from actimap.host.recognition.hmm import DiscreteHmmBank
from actimap.host.recognition.viterbi import BoundedViterbi
from actimap.host.recognition.vq import Codebook
from actimap.tools.train import mlp_from_sklearn

logging.getLogger("hmmlearn").setLevel(logging.ERROR)


def random_hmm(rng, states, symbols, sparse=False):
    start = rng.dirichlet(np.ones(states))
    trans = rng.dirichlet(np.ones(states) * 0.5, size=states)
    if sparse:   # some transitions impossible, as in the body HMM
        trans = trans * (rng.random((states, states)) > 0.4)
        np.fill_diagonal(trans, trans.diagonal() + 0.5)
        trans /= trans.sum(axis=1, keepdims=True)
    emit = rng.dirichlet(np.ones(symbols) * 0.7, size=states)
    model = CategoricalHMM(n_components=states, n_features=symbols, init_params="", params="")
    model.startprob_, model.transmat_, model.emissionprob_ = start, trans, emit
    return model


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), length=st.integers(1, 60))
def test_forward_log_likelihood_matches_hmmlearn(seed, length):
    rng = np.random.default_rng(seed)
    models = [random_hmm(rng, 4, 7) for _ in range(3)]
    bank = DiscreteHmmBank([m.startprob_ for m in models], [m.transmat_ for m in models],
                           [m.emissionprob_ for m in models])
    symbols = rng.integers(0, 7, length)
    ours = bank.log_likelihood(symbols)
    theirs = [m.score(symbols[:, None]) for m in models]
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9)


def test_empty_window_scores_zero():
    rng = np.random.default_rng(1)
    m = random_hmm(rng, 3, 4)
    bank = DiscreteHmmBank([m.startprob_], [m.transmat_], [m.emissionprob_])
    assert bank.log_likelihood([]).tolist() == [0.0]


def decode_online(model, symbols, max_delay):
    viterbi = BoundedViterbi(model.startprob_, model.transmat_, max_delay)
    decisions = []
    lags = []
    for k, s in enumerate(symbols):
        for index, state, post in viterbi.step(model.emissionprob_[:, s]):
            decisions.append((index, state, post))
            lags.append(k - index)
    decisions.extend(viterbi.flush())
    return decisions, lags


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), length=st.integers(1, 80))
def test_unbounded_delay_equals_viterbi_and_forward_backward(seed, length):
    rng = np.random.default_rng(seed)
    model = random_hmm(rng, 4, 5, sparse=seed % 2 == 0)
    symbols, _ = model.sample(length, random_state=seed)
    decisions, _ = decode_online(model, symbols[:, 0], max_delay=10_000)
    assert [d[0] for d in decisions] == list(range(length))
    log_p, path = model.decode(symbols, algorithm="viterbi")
    ours = np.array([d[1] for d in decisions])
    # Ties aside, the decoded path is the Viterbi path: compare path scores.
    def score(p):
        s = np.log(model.startprob_[p[0]]) + np.log(model.emissionprob_[p[0], symbols[0, 0]])
        for a, b, o in zip(p[:-1], p[1:], symbols[1:, 0]):
            s += np.log(model.transmat_[a, b]) + np.log(model.emissionprob_[b, o])
        return s
    assert score(ours) == pytest.approx(log_p, rel=1e-9, abs=1e-9)
    # The last step's posterior sees every observation: hmmlearn's forward-backward.
    posterior = model.predict_proba(symbols)
    np.testing.assert_allclose(decisions[-1][2], posterior[-1], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), length=st.integers(1, 120), max_delay=st.integers(0, 4))
def test_bounded_delay_decides_every_step_once_in_time_and_consistently(seed, length, max_delay):
    rng = np.random.default_rng(seed)
    model = random_hmm(rng, 5, 6, sparse=True)
    symbols, _ = model.sample(length, random_state=seed)
    decisions, lags = decode_online(model, symbols[:, 0], max_delay)
    assert [d[0] for d in decisions] == list(range(length))
    assert max(lags, default=0) <= max_delay
    path = [d[1] for d in decisions]
    # Forced decisions prune disagreeing survivors, so the path never takes an
    # impossible transition.
    for a, b in zip(path[:-1], path[1:]):
        assert model.transmat_[a, b] > 0
    for _, _, post in decisions:
        assert post.sum() == pytest.approx(1.0)


def test_missing_observations_lower_confidence():
    start = np.array([0.5, 0.5])
    trans = np.array([[0.95, 0.05], [0.05, 0.95]])
    viterbi = BoundedViterbi(start, trans, max_delay=0)
    for _ in range(20):
        viterbi.step(np.array([0.9, 0.1]))
    sure = viterbi.filtered[0]
    for _ in range(8):
        viterbi.step(np.ones(2))   # lost samples: no evidence
    assert viterbi.filtered[0] < sure
    assert viterbi.filtered[0] > 0.5   # the last decision carries on


def test_mlp_export_matches_sklearn():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, 5))
    y3 = np.digitize(x[:, 0] + 0.5 * x[:, 1] ** 2, [-0.5, 0.8])
    y2 = (x[:, 2] * x[:, 3] > 0).astype(int)
    mean, scale = np.zeros(5), np.ones(5)
    for clf, y in ((MLPClassifier((8,), max_iter=300, random_state=0), y3),
                   (MLPClassifier((6, 4), max_iter=300, random_state=0), y2),
                   (LogisticRegression(max_iter=500), y3),
                   (LogisticRegression(max_iter=500), y2)):
        clf.fit(x, y)
        ours = mlp_from_sklearn(clf, mean, scale).predict_proba(x)
        np.testing.assert_allclose(ours, clf.predict_proba(x), rtol=1e-7, atol=1e-9)


def test_codebook_matches_kmeans():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(500, 6)) * [1, 2, 3, 0.5, 0.1, 4] + 3
    mean, scale = x.mean(axis=0), x.std(axis=0)
    km = KMeans(12, n_init=1, random_state=0).fit((x - mean) / scale)
    book = Codebook(km.cluster_centers_, mean, scale)
    assert (book.encode(x) == km.predict((x - mean) / scale)).all()
    assert book.encode(x[0]).shape == (1,)
