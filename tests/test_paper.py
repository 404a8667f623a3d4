"""`actimap paper`: the paper's Tables 4 and 5, and soft against hard evidence."""

import itertools
import json
import math

import numpy as np
import pytest
from PIL import Image

from actimap.host.cli import main
from actimap.host.mapping.semantic import SemanticModel
from actimap.tools import paper as sim


@pytest.fixture(scope="module")
def model():
    return SemanticModel.default()


def test_table4_reproduces_the_paper(model):
    rows = sim.table4(model)
    assert [r["estimate"] for r in rows] == [r["furniture"] for r in rows]
    for row, e, mi in zip(rows, sim.PAPER_TABLE4_ENTROPY, sim.PAPER_TABLE4_MI):
        assert row["entropy_bits"] == pytest.approx(e, abs=0.001)
        assert row["mutual_information_bits"] == pytest.approx(mi, abs=0.001)


def test_table4_revisits_are_the_same_belief(model):
    rows = sim.table4(model)
    # t6 revisits the refrigerator of t3: MI is the drop from t3's entropy, not from log2 5.
    assert rows[5]["mutual_information_bits"] == pytest.approx(
        rows[2]["entropy_bits"] - rows[5]["entropy_bits"])
    assert rows[6]["mutual_information_bits"] == pytest.approx(
        rows[4]["entropy_bits"] - rows[6]["entropy_bits"])


def test_compositions_are_all_count_vectors():
    counts = sim.compositions(5, 5)
    assert len(counts) == math.comb(9, 4)
    assert (counts.sum(axis=1) == 5).all() and (counts >= 0).all()
    assert len({tuple(r) for r in counts}) == len(counts)


def test_exact_confusion_matches_brute_force_over_sequences(model):
    """For K = 2 enumerate all (O, LT) visit sequences directly: an independent check of
    the count-vector shortcut."""
    p_o_f = model.observation_given_furniture()
    p_l_f = model.location_given_furniture
    n = len(model.furniture)
    brute = np.zeros((n, n))
    visits = [(o, lt) for o in range(p_o_f.shape[0]) for lt in range(p_l_f.shape[0])]
    for sequence in itertools.product(visits, repeat=2):
        likelihood = np.ones(n)
        for o, lt in sequence:
            likelihood = likelihood * p_o_f[o] * p_l_f[lt]
        brute[int(np.argmax(np.log(likelihood))), :] += likelihood
    np.testing.assert_allclose(sim.confusion_exact(model, 2), brute, atol=1e-12)


def test_table5_exact_against_monte_carlo_and_the_paper(model):
    exact = sim.confusion_exact(model, 5)
    np.testing.assert_allclose(exact.sum(axis=0), 1.0)
    monte_carlo = sim.confusion_monte_carlo(model, 5, 100000, seed=1)
    assert np.abs(exact - monte_carlo).max() <= 0.005
    paper_diagonal = np.diag(np.array(sim.PAPER_TABLE5))
    assert np.abs(np.diag(exact) - paper_diagonal).max() <= 0.01
    assert np.abs(np.diag(monte_carlo) - paper_diagonal).max() <= 0.01


def test_the_papers_table5_refrigerator_column_does_not_sum_to_one():
    """docs/paper-reproduction.md: the printed 0.0069 (decision sofa, true refrigerator)
    makes that column sum to 1.0062, every other column sums to 1 ± 0.0001."""
    sums = np.array(sim.PAPER_TABLE5).sum(axis=0)
    assert sums[2] == pytest.approx(1.0062, abs=1e-9)
    assert np.abs(np.delete(sums, 2) - 1.0).max() <= 0.0001


def test_accuracy_grows_with_visits(model):
    accuracy = sim.accuracy_by_visits(model, 6)
    assert accuracy.shape == (6, 5)
    assert (accuracy[-1] > accuracy[0]).all()


def test_table5_json_and_plot_from_the_command_line(capsys, tmp_path):
    plot = tmp_path / "accuracy.png"
    assert main(["paper", "table5", "--visits", "3", "--json", "--plot", str(plot)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) >= {"confusion", "accuracy"}
    assert np.array(result["confusion"]).shape == (5, 5)
    assert result["accuracy"] == pytest.approx(np.diag(result["confusion"]).tolist())
    with Image.open(plot) as picture:
        assert picture.size == (760, 480)
        # the table's line (orange) is drawn somewhere
        assert (np.asarray(picture.convert("RGB")) == (255, 127, 14)).all(axis=2).any()


def test_table4_command_prints_every_step(capsys):
    assert main(["paper", "table4", "--json"]) == 0
    steps = json.loads(capsys.readouterr().out)["steps"]
    assert len(steps) == 7 and steps[3]["estimate"] == "table"
    assert main(["paper", "table4"]) == 0
    text = capsys.readouterr().out
    assert "1.134" in text and "0.376" in text


def test_bad_trial_count_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["paper", "table5", "--trials", "0"])
    assert exit_info.value.code == 2


def test_vote_recogniser_confusion_is_a_confusion_matrix(model):
    _, counts, _, decision, confusion = sim.vote_recogniser(model, 0.38, 5)
    np.testing.assert_allclose(confusion.sum(axis=0), 1.0)
    assert 0.8 < np.diag(confusion).mean() < 0.87  # near Table 1's mean diagonal, 0.84
    assert len(counts) == math.comb(9, 4) and decision.shape == (len(counts),)


def test_soft_evidence_never_worse_and_better_when_uncertain(model):
    """Same simulated visits, decided from hard labels and from calibrated posteriors."""
    gains = []
    for error in (0.1, 0.3, 0.45, 0.6):
        row = sim.soft_evidence_study(model, error, trials=20000, seed=3)
        gains.append(row["soft_mean"] - row["hard_mean"])
    assert min(gains) >= -0.002          # Monte Carlo noise only, at the confident end
    assert gains[0] == pytest.approx(0.0, abs=0.003)
    assert gains[2] > 0.008 and gains[3] > 0.008
