"""Degraded modes (issue 15): recognition from whichever nodes still deliver, the switch
when a node goes silent or asleep and back when it returns, and the semantic map weighing
a degraded observation by its own P(O|A)."""

import numpy as np
import pytest

from actimap.host.mapping.semantic import SemanticConfig, SemanticMap, SemanticModel
from actimap.host.messages import BodyActivity, DailyActivity, NodeStatus
from actimap.host.recognition import ActivityRecognizer
from actimap.host.recognition.vocabulary import FULL_MODE
from actimap.vocabulary import LOCATIONS
from actimap.tools.evaluate import replay, score_subject
from actimap.tools.recognition_data import record_subject, samples_at
from actimap.tools.train import EVAL_SEED_BASE

#: Held-out subjects (never used in training), short scripts to keep the file quick.
SEEDS = (EVAL_SEED_BASE + 7, EVAL_SEED_BASE + 8)
#: Body accuracy each set of body nodes reaches on them (measured: docs/recognition.md).
BODY_ACCURACY = {("waist", "thigh"): 0.95, ("waist",): 0.90, ("thigh",): 0.90}


@pytest.fixture(scope="module")
def recordings():
    return [record_subject(s, steps=4, duration_s=(25.0, 40.0)) for s in SEEDS]


@pytest.mark.parametrize("nodes", list(BODY_ACCURACY))
def test_body_activities_from_any_set_of_body_nodes(recordings, nodes):
    truth, predicted = [], []
    for rec in recordings:
        recognizer = ActivityRecognizer()
        records = replay(recognizer, rec, locations=nodes)
        pairs, _ = score_subject(rec, records, recognizer.config.window_s)
        truth += pairs["body"][0]
        predicted += pairs["body"][1]
        assert recognizer.stats["mode"] == "+".join(nodes)
        assert all(r.mode == "+".join(nodes) for _, r in records if isinstance(r, DailyActivity))
    assert np.mean(np.array(truth) == np.array(predicted)) >= BODY_ACCURACY[nodes]


def into_a_walk(rec, after_s):
    """Index of a sample 1 s into the first walk after ``after_s`` (of at least 2 s): a node
    that falls silent then is lost, not asleep (it was moving)."""
    walking = (rec.body == "walking") & (rec.t >= after_s)
    start = next(k for k in np.flatnonzero(walking) if walking[k:k + 40].all())
    return int(start) + 20


def test_thigh_lost_mid_stream_switches_mode_and_back(recordings):
    rec = recordings[0]
    first = into_a_walk(rec, 10.0)
    stop = first + 400                       # 20 s without the thigh
    recognizer = ActivityRecognizer()
    out, seen = [], []
    for k in range(len(rec.t)):
        nodes = [loc for loc in LOCATIONS if loc != "thigh" or not first <= k < stop]
        for sample in samples_at(rec, k, nodes):
            out += recognizer.push(sample)
        out += recognizer.advance(rec.t[k])
        seen.append((recognizer.stats["mode"], recognizer.stats["nodes"]["thigh"]))
    out += recognizer.flush()
    modes = [m for m, _ in seen]
    gap = modes[first + 40:stop]             # from 2 s into the silence to its end
    assert set(gap) == {"waist+hand"}
    assert {state for _, state in seen[first + 40:stop]} == {"silent"}
    assert set(modes[stop + 40:]) == {FULL_MODE}
    assert recognizer.stats["mode_changes"] == 2
    assert recognizer.stats["mode_windows"]["waist+hand"] > 60
    # Body decisions went on through the gap, from the waist alone.
    t0, t1 = rec.t[first] + 2.0, rec.t[stop]
    inside = [r for r in out if isinstance(r, BodyActivity) and t0 <= r.t <= t1]
    assert len(inside) >= 0.9 * (t1 - t0) / recognizer.config.hop_s
    truth = [rec.body[int(round((r.t - 0.5) / 0.05))] for r in inside]
    assert np.mean([r.label == t for r, t in zip(inside, truth)]) >= 0.85


def test_a_sleep_report_makes_a_node_asleep_until_it_sends_again(recordings):
    rec = recordings[0]
    recognizer = ActivityRecognizer()
    quiet = into_a_walk(rec, 10.0)          # moving: the stillness rule alone says "lost"
    for k in range(quiet):
        for sample in samples_at(rec, k):
            recognizer.push(sample)
    recognizer.status(NodeStatus(t=float(rec.t[quiet]), node_id=2, location="thigh",
                                 power_state="sleep", battery_mv=3700))
    for k in range(quiet, quiet + 60):
        for sample in samples_at(rec, k, ("waist", "hand")):
            recognizer.push(sample)
    assert recognizer.stats["nodes"]["thigh"] == "asleep"
    assert recognizer.stats["mode"] == FULL_MODE      # its last second stands in for it
    for k in range(quiet + 60, quiet + 100):
        for sample in samples_at(rec, k):
            recognizer.push(sample)
    assert recognizer.stats["nodes"]["thigh"] == "live"


def test_a_node_gone_while_still_is_lost_once_the_body_moves_without_it(recordings):
    """The thigh falls silent 12 s into a seated or lying hold, as a sleeping node would,
    and never sends again: while the body stays still its last second stands in for it;
    once the wearer gets up and it has not woken within the grace, it is gone."""
    rec = recordings[0]
    held = (rec.body == "sitting") | (rec.body == "lying")
    start = next(k for k in np.flatnonzero(held) if held[k:k + 400].all())
    end = start + int(np.argmin(held[start:]))           # the hold's last sample + 1
    gone = start + 240
    walk = into_a_walk(rec, rec.t[end])
    recognizer = ActivityRecognizer()
    seen, out = {}, []
    for k in range(len(rec.t)):
        nodes = [loc for loc in LOCATIONS if loc != "thigh" or k < gone]
        for sample in samples_at(rec, k, nodes):
            out += recognizer.push(sample)
        out += recognizer.advance(rec.t[k])
        seen[k] = (recognizer.stats["mode"], recognizer.stats["nodes"]["thigh"])
    assert {seen[k] for k in range(gone + 40, end - 20)} == {(FULL_MODE, "asleep")}
    settled = walk + int(recognizer.config.wake_grace_s / 0.05)   # the grace is over by then
    assert {seen[k] for k in range(settled, len(rec.t))} == {("waist+hand", "silent")}
    assert recognizer.stats["gone"]["thigh"] > 0 == recognizer.stats["gone"]["waist"]
    # The walks after it are walking, from the waist alone (the stale seated thigh would
    # say still).
    walks = [r for r in out if isinstance(r, BodyActivity) and r.t >= rec.t[settled]
             and rec.body[int(round((r.t - 0.5) / 0.05))] == "walking"]
    assert len(walks) > 20
    assert np.mean([r.label == "walking" for r in walks]) >= 0.9


def observed_entropy(model, mode, label="eating"):
    semantic = SemanticMap(model=model, config=SemanticConfig(evidence="hard"))
    belief = semantic.observe(1.0, 0.0, 0.0, DailyActivity(t=1.0, label=label, mode=mode))
    return belief.entropy_bits


def test_semantic_map_weighs_a_waist_only_observation_less():
    model = SemanticModel.household()
    assert {"waist+thigh", "waist", "thigh"} <= set(model.observation_given_activity_by_mode)
    full = observed_entropy(model, FULL_MODE)
    waist = observed_entropy(model, "waist")
    assert waist > full                       # the posterior moved less
    # The default DailyActivity is a full-mode one; a label alone uses the default P(O|A).
    assert observed_entropy(model, DailyActivity(t=0, label="x").mode) == pytest.approx(full)


def test_per_mode_confusions_round_trip_and_old_files_load():
    model = SemanticModel.household()
    again = SemanticModel.from_dict(model.to_dict())
    for mode, matrix in model.observation_given_activity_by_mode.items():
        np.testing.assert_allclose(again.observation_given_activity_by_mode[mode], matrix)
    paper = SemanticModel.default()          # no per-mode tables: every mode uses its P(O|A)
    np.testing.assert_array_equal(paper.observation_given_furniture("waist"),
                                  paper.observation_given_furniture())
    n = len(model.activities)
    waist = model.with_observation_model(np.eye(n), mode="waist")
    np.testing.assert_array_equal(waist.observation_given_activity_by_mode["waist"], np.eye(n))
    np.testing.assert_array_equal(waist.observation_given_activity, model.observation_given_activity)


def mean_information_bits(recordings, nodes, evidence):
    """Mean entropy drop (bits) one bout's last emission gives a fresh place."""
    model = SemanticModel.household()
    drops = []
    for rec in recordings:
        bouts = {r.t_start: r for _, r in replay(ActivityRecognizer(), rec, locations=nodes)
                 if isinstance(r, DailyActivity)}
        for r in bouts.values():
            semantic = SemanticMap(model=model, config=SemanticConfig(evidence=evidence))
            belief = semantic.observe(1.0, 0.0, 0.0, r)
            drops.append(np.log2(len(model.furniture)) - belief.entropy_bits)
    return float(np.mean(drops))


@pytest.mark.parametrize("evidence", ["soft", "hard"])
def test_recognised_waist_only_bouts_are_weaker_evidence(recordings, evidence):
    """What the agent does (soft evidence: each mode's own calibration) and the hard update
    (each mode's P(O|A)): a waist-only bout tells the map less than a full one."""
    full = mean_information_bits(recordings, LOCATIONS, evidence)
    waist = mean_information_bits(recordings, ("waist",), evidence)
    assert waist < 0.75 * full
