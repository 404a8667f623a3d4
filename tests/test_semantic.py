"""The semantic model, the furniture belief (eqs. 1–2, soft evidence) and the places."""

import json
import math

import numpy as np
import pytest

from actimap.host.errors import InputError
from actimap.host.mapping.location_type import OccupancyView
from actimap.host.mapping.semantic import (
    FurnitureBelief, SemanticConfig, SemanticMap, SemanticModel, entropy_bits)
from actimap.host.messages import DailyActivity

FURNITURE = ("bed", "bath_sink", "refrigerator", "table", "sofa")


@pytest.fixture(scope="module")
def paper():
    return SemanticModel.default()


# -- the model file ---------------------------------------------------------------------


def test_default_model_is_the_papers_tables(paper):
    assert paper.furniture == FURNITURE
    assert paper.location_types == ("free", "wall", "corner", "between_walls", "enclosed")
    # Spot entries of Tables 1-3 (rows/columns as printed in the paper).
    assert paper.observation_given_activity[paper.observation_index("using_sink"),
                                            paper.activity_index("opening_fridge")] == pytest.approx(0.14)
    assert paper.activity_given_furniture[paper.activity_index("sitting_on_sofa"),
                                          paper.furniture_index("bed")] == pytest.approx(0.33)
    assert paper.location_given_furniture[paper.location_index("free"),
                                          paper.furniture_index("table")] == pytest.approx(0.60)


def test_equation_1_against_hand_computed_values(paper):
    p_o_f = paper.observation_given_furniture()
    lying = paper.observation_index("lying")
    # P(O=lying | F) = sum_A P(lying | A) P(A | F), Tables 1 and 2 by hand.
    hand = {
        "bed": 0.89 * 0.60 + 0.01 * 0.01 + 0.01 * 0.01 + 0.01 * 0.05 + 0.01 * 0.33,
        "bath_sink": 0.89 * 0.01 + 0.01 * 0.65 + 0.01 * 0.30 + 0.01 * 0.02 + 0.01 * 0.02,
        "sofa": 0.89 * 0.16 + 0.01 * 0.02 + 0.01 * 0.01 + 0.01 * 0.10 + 0.01 * 0.71,
    }
    assert hand["bed"] == pytest.approx(0.538)
    for furniture, value in hand.items():
        assert p_o_f[lying, paper.furniture_index(furniture)] == pytest.approx(value, abs=1e-12)
    np.testing.assert_allclose(p_o_f.sum(axis=0), 1.0)


def test_equation_2_first_update_against_hand_computation(paper):
    belief = FurnitureBelief(paper)
    assert belief.entropy_bits == pytest.approx(math.log2(5))
    update = belief.update_hard("lying", "wall")
    # P(lying|F) (eq. 1, by hand) times P(wall|F) (Table 3), uniform prior, normalised.
    lying = [0.538, 0.0188, 0.0188, 0.0188, 0.1508]
    wall = [0.50, 0.40, 0.47, 0.30, 0.50]
    joint = [a * b for a, b in zip(lying, wall)]
    expected = [j / sum(joint) for j in joint]
    np.testing.assert_allclose(belief.probabilities, expected, atol=1e-12)
    assert expected[0] == pytest.approx(0.73418, abs=1e-5)
    assert update.label == belief.label == "bed"
    hand_h = -sum(p * math.log2(p) for p in expected)
    assert update.entropy_bits == pytest.approx(hand_h)
    assert update.mutual_information_bits == pytest.approx(math.log2(5) - hand_h)
    assert update.mutual_information_bits == pytest.approx(1.188, abs=0.001)  # Table 4, t1


def test_second_visit_multiplies_in_again(paper):
    belief = FurnitureBelief(paper)
    belief.update_hard("opening_fridge", "corner")
    first = belief.probabilities.copy()
    update = belief.update_hard("opening_fridge", "corner")
    likelihood = (paper.observation_given_furniture()[paper.observation_index("opening_fridge")]
                  * paper.location_given_furniture[paper.location_index("corner")])
    np.testing.assert_allclose(belief.probabilities, first * likelihood / (first * likelihood).sum())
    assert update.entropy_bits < update.entropy_before_bits


def test_entropy_in_bits():
    assert entropy_bits([0.5, 0.5]) == pytest.approx(1.0)
    assert entropy_bits([1.0, 0.0, 0.0]) == 0.0
    assert entropy_bits([0.25] * 4) == pytest.approx(2.0)


def test_label_ties_go_to_the_first_type(paper):
    assert FurnitureBelief(paper).label == "bed"


# -- soft evidence ----------------------------------------------------------------------


def test_soft_evidence_equal_to_the_label_posterior_is_the_hard_update(paper):
    """A posterior that knows no more than the label (q(A) ∝ P(O=o|A), uniform prior) must
    give exactly the hard-label update: virtual evidence generalises eq. 1."""
    for observed in paper.observations:
        q = paper.observation_given_activity[paper.observation_index(observed)]
        posterior = dict(zip(paper.activities, q / q.sum()))
        hard, soft = FurnitureBelief(paper), FurnitureBelief(paper)
        hard.update_hard(observed, "corner")
        soft.update_soft(posterior, "corner")
        np.testing.assert_allclose(soft.probabilities, hard.probabilities, rtol=1e-12)


def test_uninformative_posterior_leaves_the_belief_alone(paper):
    """q(A|x) = pi(A) means the data said nothing: the belief must not move."""
    belief = FurnitureBelief(paper, prior=[0.1, 0.2, 0.3, 0.15, 0.25])
    before = belief.probabilities.copy()
    update = belief.update_soft(dict(zip(paper.activities, paper.activity_prior)))
    np.testing.assert_allclose(belief.probabilities, before, rtol=1e-12)
    assert update.mutual_information_bits == pytest.approx(0.0, abs=1e-12)


def test_soft_evidence_divides_out_the_recognisers_prior(paper):
    """With a recogniser trained under prior pi, the likelihood ratio is q/pi: a posterior
    equal to a skewed prior is still no evidence, and the same q under a different pi
    moves the belief differently."""
    data = paper.to_dict()
    data["activity_prior"] = dict(zip(paper.activities, [0.4, 0.15, 0.15, 0.15, 0.15]))
    skewed = SemanticModel.from_dict(data)
    belief = FurnitureBelief(skewed)
    belief.update_soft(dict(zip(paper.activities, [0.4, 0.15, 0.15, 0.15, 0.15])))
    np.testing.assert_allclose(belief.probabilities, 0.2)
    q = {"lying": 0.5, "sitting_on_sofa": 0.5}
    uniform, skewed_belief = FurnitureBelief(paper), FurnitureBelief(skewed)
    uniform.update_soft(q)
    skewed_belief.update_soft(q)
    # lying's ratio shrinks by 0.2/0.4 relative to sitting's 0.2/0.15 under the skewed prior.
    ratios = np.array([0.5 / 0.4, 0, 0, 0, 0.5 / 0.15])
    expected = ratios @ paper.activity_given_furniture
    np.testing.assert_allclose(skewed_belief.probabilities, expected / expected.sum())
    assert not np.allclose(uniform.probabilities, skewed_belief.probabilities)


def test_soft_evidence_over_unknown_labels_is_not_applied(paper):
    belief = FurnitureBelief(paper)
    update = belief.update_soft({"juggling": 1.0})
    assert not update.applied
    np.testing.assert_allclose(belief.probabilities, 0.2)


# -- observation model from the recogniser's evaluation ----------------------------------


def test_observation_model_from_evaluate_json(paper):
    labels = ["sitting_on_sofa", "eating", "lying", "using_sink", "opening_fridge", "cooking"]
    n = len(labels)
    matrix = np.full((n, n), 0.02)
    np.fill_diagonal(matrix, 0.9)
    evaluation = json.loads(json.dumps({"accuracy": {"daily": 0.9}, "labels": labels,
                                        "confusion": matrix.tolist()}))
    model = paper.with_observation_model(evaluation)
    assert model.observations == tuple(labels)
    p = model.observation_given_activity
    assert p.shape == (6, 5)
    assert p[labels.index("lying"), model.activity_index("lying")] == pytest.approx(0.9)
    np.testing.assert_allclose(p.sum(axis=0), 1.0)
    # "cooking" is a possible observation, though no furniture of this model explains it well.
    belief = FurnitureBelief(model)
    assert belief.update_hard("cooking").applied


def test_observation_model_missing_an_activity_is_an_input_error(paper):
    with pytest.raises(InputError, match="opening_fridge"):
        paper.with_observation_model(np.eye(4).tolist(),
                                     labels=["lying", "using_sink", "eating", "sitting_on_sofa"])


def test_hard_update_without_observation_model_says_what_to_do(paper):
    data = paper.to_dict()
    del data["observation_given_activity"]
    model = SemanticModel.from_dict(data)
    with pytest.raises(ValueError, match="confusion"):
        FurnitureBelief(model).update_hard("lying")
    FurnitureBelief(model).update_soft({"lying": 1.0})  # soft evidence needs no P(O|A)


# -- model file errors and extensions ---------------------------------------------------


def test_model_round_trips_through_its_file_layout(paper, tmp_path):
    path = tmp_path / "model.json"
    path.write_text(json.dumps(paper.to_dict()))
    again = SemanticModel.load(path)
    assert again.furniture == paper.furniture
    np.testing.assert_allclose(again.observation_given_furniture(),
                               paper.observation_given_furniture())
    assert again.footprints == paper.footprints


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(colour="red"), "unknown key 'colour'"),
    (lambda d: d.update(version=2), "version 2"),
    (lambda d: d["activity_given_furniture"]["bed"].update(lying=0.9), "sum to 1.3000"),
    (lambda d: d["location_given_furniture"].pop("sofa"), "location_given_furniture.sofa"),
    (lambda d: d["activity_given_furniture"]["bed"].update(dancing=0.0), "dancing"),
    (lambda d: d.update(furniture=["bed", "bed"]), "twice"),
    (lambda d: d["footprint"].update(sofa={"width_m": -1, "depth_m": 1}), "positive"),
])
def test_bad_model_files_name_the_problem(paper, tmp_path, change, message):
    data = paper.to_dict()
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match=message) as err:
        SemanticModel.load(path)
    assert str(path) in str(err.value)


def test_unreadable_model_file(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        SemanticModel.load(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("furniture = [")
    with pytest.raises(InputError, match="not a valid model file"):
        SemanticModel.load(broken)


def test_user_model_with_more_furniture_and_activities(tmp_path):
    """A user adds a chair and an activity; the whole chain works with the new names."""
    path = tmp_path / "home.toml"
    path.write_text("""
furniture = ["bed", "chair"]
activities = ["lying", "sitting_on_chair"]
[activity_given_furniture.bed]
lying = 0.8
sitting_on_chair = 0.2
[activity_given_furniture.chair]
lying = 0.05
sitting_on_chair = 0.95
[location_given_furniture.bed]
wall = 0.5
corner = 0.5
[location_given_furniture.chair]
free = 0.7
wall = 0.3
[observation_given_activity.lying]
lying = 0.9
sitting_on_chair = 0.1
[observation_given_activity.sitting_on_chair]
lying = 0.2
sitting_on_chair = 0.8
""")
    model = SemanticModel.load(path)
    semantic = SemanticMap(model, SemanticConfig(evidence="hard"))
    for t in range(3):
        belief = semantic.observe(t, 1.0, 1.0, "sitting_on_chair")
    assert belief.label == "chair" and belief.observations == 3
    assert set(belief.posterior) == {"bed", "chair"}


# -- places -----------------------------------------------------------------------------


def test_observations_join_the_nearest_place_within_the_radius(paper):
    semantic = SemanticMap(paper)
    a = semantic.observe(0.0, 0.0, 0.0, "lying")
    b = semantic.observe(1.0, 2.0, 0.0, "eating")
    c = semantic.observe(2.0, 0.5, 0.1, "lying")   # 0.51 m from place 1: joins it
    d = semantic.observe(3.0, 1.3, 0.0, "eating")  # 0.7 m from place 2 only: new place
    e = semantic.observe(4.0, 1.55, 0.0, "eating")  # 0.25 m from place 3, 0.45 from 2
    assert (a.place_id, b.place_id, c.place_id, d.place_id, e.place_id) == (1, 2, 1, 3, 3)
    assert len(semantic.places) == 3
    assert c.x == pytest.approx(0.25) and c.y == pytest.approx(0.05)  # mean of members
    assert c.observations == 2


def test_association_radius_is_configurable(paper):
    semantic = SemanticMap(paper, SemanticConfig(association_radius_m=1.0))
    semantic.observe(0.0, 0.0, 0.0, "lying")
    assert semantic.observe(1.0, 0.9, 0.0, "lying").place_id == 1


def test_revisits_sharpen_the_belief_and_keep_a_history(paper):
    semantic = SemanticMap(paper)
    entropies = [semantic.observe(t, 3.0, 2.0, "opening_fridge").entropy_bits for t in range(4)]
    assert all(b < a for a, b in zip(entropies, entropies[1:]))
    place = semantic.places[0]
    assert [h["t"] for h in place.history] == [0.0, 1.0, 2.0, 3.0]
    assert place.history[-1] == {"t": 3.0, "activity": "opening_fridge",
                                 "location_type": None, "entropy_bits": entropies[-1]}
    assert place.label == "refrigerator"


def test_daily_activity_posterior_is_used_in_soft_mode(paper):
    posterior = {"using_sink": 0.45, "opening_fridge": 0.55}
    activity = DailyActivity(t=5.0, label="opening_fridge", t_start=1.0, posterior=posterior)
    soft = SemanticMap(paper).observe(5.0, 0.0, 0.0, activity)
    hard = SemanticMap(paper, SemanticConfig(evidence="hard")).observe(5.0, 0.0, 0.0, activity)
    reference_soft, reference_hard = FurnitureBelief(paper), FurnitureBelief(paper)
    reference_soft.update_soft(posterior)
    reference_hard.update_hard("opening_fridge")
    np.testing.assert_allclose(list(soft.posterior.values()), reference_soft.probabilities)
    np.testing.assert_allclose(list(hard.posterior.values()), reference_hard.probabilities)
    no_posterior = DailyActivity(t=5.0, label="opening_fridge")
    fallback = SemanticMap(paper).observe(5.0, 0.0, 0.0, no_posterior)
    assert fallback.posterior == hard.posterior


def test_location_type_comes_from_the_grid_at_each_observation(paper):
    """A place by a wall gets 'wall' from the grid and the P(wall|F) factor in its update."""
    resolution = 0.05
    probability = np.full((120, 120), 0.05)
    probability[10, 10:110] = 0.95      # a 5 m wall along y = 0.5 m ... 0.55 m
    probability[11:19, 40:60] = 0.95    # a 1 m x 0.4 m piece against it (drawn filled)
    grid = OccupancyView(probability, resolution, (0.0, 0.0))
    semantic = SemanticMap(paper, SemanticConfig(evidence="hard"))
    belief = semantic.observe(0.0, 2.5, 1.3, "using_sink", grid)
    assert belief.location_type == "wall"
    reference = FurnitureBelief(paper)
    reference.update_hard("using_sink", "wall")
    np.testing.assert_allclose(list(belief.posterior.values()), reference.probabilities)
    assert semantic.places[0].history[0]["location_type"] == "wall"
    # Without a grid no location factor enters.
    blind = SemanticMap(paper, SemanticConfig(evidence="hard")).observe(0.0, 2.5, 1.3, "using_sink")
    assert blind.location_type is None
    reference = FurnitureBelief(paper)
    reference.update_hard("using_sink")
    np.testing.assert_allclose(list(blind.posterior.values()), reference.probabilities)


def test_bad_settings_are_refused(paper):
    with pytest.raises(ValueError):
        SemanticMap(paper, SemanticConfig(evidence="fuzzy"))
    with pytest.raises(ValueError):
        SemanticMap(paper, SemanticConfig(association_radius_m=0))
    with pytest.raises(ValueError, match="unknown location type"):
        FurnitureBelief(paper).update_hard("lying", "attic")
