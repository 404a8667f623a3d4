"""The fleet's pure core: EM over unlabelled places, the message schema and model checks,
and re-scoring a semantic map exactly from its kept evidence (no Zenoh here)."""

import json
import math

import numpy as np
import pytest

from actimap.host.fleet import schema
from actimap.host.fleet.learn import PlaceEvidence, learn
from actimap.host.mapping.semantic import SemanticMap, SemanticModel
from actimap.host.messages import DailyActivity


@pytest.fixture(scope="module")
def household():
    return SemanticModel.household()


def _population(model):
    """The shipped tables, but people read in bed and work at the dining table."""
    p = np.zeros_like(model.activity_given_furniture)
    typical = {"bed": "lying", "bath_sink": "using_sink", "refrigerator": "opening_fridge",
               "table": "eating", "sofa": "sitting_on_sofa", "chair": "sitting_on_chair",
               "shelf": "reading", "desk": "using_computer", "kitchen_counter": "cooking"}
    for f, a in typical.items():
        p[model.activity_index(a), model.furniture_index(f)] = 1.0
    bed, table = model.furniture_index("bed"), model.furniture_index("table")
    p[:, bed] = 0.0
    p[model.activity_index("lying"), bed] = 0.6
    p[model.activity_index("reading"), bed] = 0.4
    p[:, table] = 0.0
    p[model.activity_index("eating"), table] = 0.6
    p[model.activity_index("using_computer"), table] = 0.4
    return p


def _places(model, population, n_places, rng, visits=3):
    """Places of random types, each visited ``visits`` times; the recogniser is right
    with probability 0.97 and its likelihood says so; the location type is the type's
    typical one 80 % of the time."""
    n_a, n_f = population.shape
    n_l = len(model.location_types)
    typical_lt = np.argmax(model.location_given_furniture, axis=0)
    places, truth = [], []
    for _ in range(n_places):
        f = int(rng.integers(n_f))
        rows, lts = [], []
        for _ in range(visits):
            a = int(rng.choice(n_a, p=population[:, f]))
            row = np.full(n_a, 0.03 / (n_a - 1))
            row[a] = 0.97
            rows.append(row)
            lts.append(int(typical_lt[f]) if rng.random() < 0.8 else int(rng.integers(n_l)))
        places.append(PlaceEvidence(np.array(rows), np.array(lts)))
        truth.append(f)
    return places, np.array(truth)


def test_em_recovers_the_population_without_labels(household):
    population = _population(household)
    places, truth = _places(household, population, 400, np.random.default_rng(1))
    learned = learn(places, household.activity_given_furniture,
                    household.location_given_furniture)
    assert np.abs(learned.activity_given_furniture - population).mean() < 0.02
    assert np.abs(household.activity_given_furniture - population).mean() > 0.05
    np.testing.assert_allclose(learned.activity_given_furniture.sum(0), 1.0)
    np.testing.assert_allclose(learned.location_given_furniture.sum(0), 1.0)
    # the latent types keep their names (no label switching) and the places their types
    assert (np.argmax(learned.responsibilities, axis=1) == truth).mean() > 0.95
    assert 1 < learned.iterations < 200


def test_em_gives_the_prior_back_without_evidence_and_never_a_zero(household):
    prior_a, prior_l = household.activity_given_furniture, household.location_given_furniture
    nothing = learn([], prior_a, prior_l)
    np.testing.assert_array_equal(nothing.activity_given_furniture, prior_a)
    only_beds, _ = _places(household, _population(household), 30,
                           np.random.default_rng(2))
    learned = learn(only_beds, prior_a, prior_l)
    assert (learned.activity_given_furniture > 0).all()


def test_em_rejects_evidence_that_is_not_a_likelihood(household):
    bad = PlaceEvidence(np.array([[math.nan] * len(household.activities)]), np.array([0]))
    with pytest.raises(ValueError, match="finite"):
        learn([bad], household.activity_given_furniture, household.location_given_furniture)


# -- re-scoring: exact, from the kept evidence ------------------------------------------


def _observed_map(model):
    semantic = SemanticMap(model, location_classifier=lambda grid, x, y: "wall")
    visits = [(0.0, 1.0, 1.0, "reading"), (50.0, 1.1, 1.0, "lying"),
              (90.0, 4.0, 2.0, "using_computer"), (120.0, 4.0, 2.1, "eating")]
    for t, x, y, label in visits:
        posterior = {a: (0.9 if a == label else 0.1 / 8) for a in model.activities}
        semantic.observe(t, x, y, DailyActivity(t=t, label=label, posterior=posterior),
                         grid=object())
    return semantic


def test_rescoring_equals_having_run_with_that_model_from_the_start(household):
    population = _population(household)
    fleet_model = SemanticModel(
        household.furniture, household.activities, population * 0.9 + 0.1 / 9,
        household.location_given_furniture, household.observation_given_activity,
        activity_prior=household.activity_prior, footprints=household.footprints)
    rescored = _observed_map(household)
    rescored.rescore(fleet_model)
    fresh = _observed_map(fleet_model)
    for a, b in zip(rescored.places, fresh.places):
        np.testing.assert_array_equal(a.belief.probabilities, b.belief.probabilities)
        assert a.history == b.history
    assert [p.label for p in rescored.places] == ["bed", "table"]
    assert [p.label for p in _observed_map(household).places] == ["bed", "desk"]


# -- the schema ---------------------------------------------------------------------------


def _places_payload(model, **changes):
    semantic = _observed_map(model)
    doc = schema.places_message("flat-1", "robot-1", 3, 120.0, semantic)
    doc.update(changes)
    return json.dumps(doc).encode()


def test_places_message_round_trips_with_its_evidence(household):
    key = schema.agent_key("flat-1", "robot-1", "places")
    doc = schema.parse_places(_places_payload(household), key, household.activities,
                              household.location_types)
    assert [p["id"] for p in doc["places"]] == [1, 2]
    assert doc["places"][0]["likelihood"].shape == (2, len(household.activities))
    assert doc["places"][0]["location_type"].tolist() == [1, 1]


@pytest.mark.parametrize("payload, why", [
    (b"\xff", "not JSON"),
    (b"[1]", "not a JSON object"),
    (b'{"schema": "actimap.places", "version": 2}', "version 2"),
    (b'{"schema": "actimap.model", "version": 1}', "schema"),
])
def test_malformed_places_messages_say_why(household, payload, why):
    key = schema.agent_key("flat-1", "robot-1", "places")
    with pytest.raises(schema.BadMessage, match=why):
        schema.parse_places(payload, key, household.activities, household.location_types)


def test_out_of_range_places_messages_are_refused(household):
    key = schema.agent_key("flat-1", "robot-1", "places")
    good = json.loads(_places_payload(household))
    cases = []
    for mutate in (lambda d: d.update(home="flat-2"),
                   lambda d: d.update(seq=-1),
                   lambda d: d["places"][0]["position"].__setitem__(0, 1e9),
                   lambda d: d["places"][0]["evidence"][0]["likelihood"].__setitem__(0, 7.0),
                   lambda d: d["places"][0]["evidence"][0].update(location_type="attic"),
                   lambda d: d.update(activities=["lying"])):
        doc = json.loads(json.dumps(good))
        mutate(doc)
        cases.append(json.dumps(doc).encode())
    cases.append(_places_payload(household).replace(b'"t":', b'"t": NaN, "x":', 1))
    for payload in cases:
        with pytest.raises(schema.BadMessage):
            schema.parse_places(payload, key, household.activities, household.location_types)
    with pytest.raises(schema.BadMessage, match="key"):
        schema.parse_places(_places_payload(household), "actimap/fleet/x/places",
                            household.activities, household.location_types)


def test_a_model_is_loaded_only_after_the_model_file_checks(household):
    good = schema.model_message(4, household, {"homes": 2}, household.name)
    version, model = schema.parse_model(schema.encode(good), household)
    assert version == 4 and model.name == "fleet-4"
    np.testing.assert_array_equal(model.activity_given_furniture,
                                  household.activity_given_furniture)
    np.testing.assert_array_equal(model.observation_given_activity,
                                  household.observation_given_activity)

    def broken(mutate):
        doc = json.loads(json.dumps(good))
        mutate(doc["model"])
        return json.dumps(doc).encode()

    bed = lambda m: m["activity_given_furniture"]["bed"]    # noqa: E731
    for payload, why in [
        (broken(lambda m: bed(m).update(lying=math.nan)), "NaN"),
        (broken(lambda m: bed(m).update(lying=0.9)), "sum"),
        (broken(lambda m: m["activity_given_furniture"].pop("sofa")), "missing"),
        (broken(lambda m: m.update(furniture=m["furniture"][:-1])), "not a declared"),
        (broken(lambda m: m["location_given_furniture"]["bed"].update(free=-0.5)),
         "non-negative"),
    ]:
        with pytest.raises(schema.BadMessage, match=why):
            schema.parse_model(payload, household)
    other = json.loads(json.dumps(good))
    other["model"]["furniture"][0], other["model"]["furniture"][1] = "bath_sink", "bed"
    with pytest.raises(schema.BadMessage, match="differ"):
        schema.parse_model(json.dumps(other).encode(), household)


# -- the offline acceptance check ------------------------------------------------------


def _run_doc(model, places, pieces):
    """A sweep run with its semantic.json: places are (activities, position)."""
    from actimap.host.mapping import semantic_io

    semantic = SemanticMap(model, location_classifier=lambda grid, x, y: "wall")
    t = 0.0
    for labels, (x, y) in places:
        for label in labels:
            posterior = {a: (0.96 if a == label else 0.005) for a in model.activities}
            semantic.observe(t, x, y, DailyActivity(t=t, label=label, posterior=posterior),
                             grid=object())
            t += 40.0
    return {"pieces": pieces, "semantic": semantic_io.to_document(semantic)}


def test_evaluate_learns_without_labels_and_scores_by_replaying_evidence(household):
    from actimap.tools import fleet_eval, worldgen

    bed_and_shelf = ((("lying", "reading"), (1.0, 2.0)), (("reading", "reading"), (4.0, 1.0)))
    # the training runs' pieces are wrong on purpose: learning must not read them
    train = [_run_doc(household, bed_and_shelf, [{"type": "sofa", "place": 1}])
             for _ in range(10)]
    test = [_run_doc(household, ((("reading", "reading", "lying"), (1.0, 2.0)),),
                     [{"type": "bed", "place": 1}, {"type": "desk", "place": None}])]
    population = fleet_eval.population_table(worldgen.HABITS["reading_in_bed"], household)
    doc = fleet_eval.evaluate(train + test, 10, household, population)
    assert doc["accuracy"] == {"shipped": 0.0, "fleet": 0.5}    # the unplaced desk: wrong
    assert doc["replay_mismatches"] == 0        # replaying = what the run itself labelled
    assert doc["learned_from_places"] == 20 and doc["test_pieces"] == 2
    assert doc["population_mean_abs_diff"] < doc["shipped_mean_abs_diff"]
