"""The online recogniser fed sample by sample, as the XBee driver delivers: timing,
accuracy on a held-out synthetic subject, radio loss and bad input."""

import math

import numpy as np
import pytest

from actimap.host.messages import BodyActivity, DailyActivity, Gesture, ImuSample
from actimap.host.recognition import ActivityRecognizer
from actimap.host.recognition.vocabulary import GESTURES
from actimap.vocabulary import BODY_ACTIVITIES, DAILY_ACTIVITIES
from actimap.tools.evaluate import replay, score_subject
from actimap.tools.recognition_data import record_subject
from actimap.tools.train import EVAL_SEED_BASE

SEED = EVAL_SEED_BASE + 123   # never used in training


@pytest.fixture(scope="module")
def recording():
    return record_subject(SEED, steps=4, duration_s=(25.0, 40.0))


@pytest.fixture(scope="module")
def clean_run(recording):
    recognizer = ActivityRecognizer()
    return recognizer, replay(recognizer, recording)


def accuracy(pairs):
    truth, predicted = pairs
    return float(np.mean(np.array(truth) == np.array(predicted)))


def test_decisions_come_within_one_second_of_their_window(clean_run):
    recognizer, records = clean_run
    assert recognizer.max_latency_s <= 1.0
    streamed = records[:-recognizer.body.max_delay - 1]   # the tail is decided by flush()
    assert streamed
    for arrived, record in streamed:
        assert 0.0 <= arrived - record.t <= 1.0, record


def test_held_out_subject_is_recognised(recording, clean_run):
    recognizer, records = clean_run
    pairs, _ = score_subject(recording, records, recognizer.config.window_s)
    assert accuracy(pairs["body"]) >= 0.95
    assert accuracy(pairs["daily"]) >= 0.85
    body = [r for _, r in records if isinstance(r, BodyActivity)]
    times = np.array([r.t for r in body])
    assert np.allclose(np.diff(times), recognizer.config.hop_s)   # one decision per window, in order
    # Every step of the script shows up as a daily activity.
    labels = {r.label for _, r in records if isinstance(r, DailyActivity)}
    assert {s for s in recording.daily if s} <= labels


def test_every_output_carries_a_posterior_over_its_vocabulary(clean_run):
    _, records = clean_run
    kinds = {BodyActivity: BODY_ACTIVITIES, Gesture: GESTURES, DailyActivity: DAILY_ACTIVITIES}
    seen = set()
    for _, r in records:
        names = kinds[type(r)]
        seen.add(type(r))
        assert set(r.posterior) == set(names)
        assert sum(r.posterior.values()) == pytest.approx(1.0)
        assert r.label == max(r.posterior, key=r.posterior.get) or isinstance(r, BodyActivity)
        assert r.label in names
    assert seen == set(kinds)


def longest_hold(recording):
    """(first, stop) sample indices of the longest activity hold."""
    active = recording.daily != ""
    edges = np.diff(np.concatenate([[0], active.astype(int), [0]]))
    runs = list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))
    return max(runs, key=lambda r: r[1] - r[0])


def hold_span(recording, seconds, after_s=2.0):
    """(t0, t1) of a gap of ``seconds`` starting ``after_s`` into the longest hold: the body
    has not been still long enough for a node to sleep, so silence there is radio loss."""
    a, _ = longest_hold(recording)
    t0 = recording.t[a] + after_s
    return t0, t0 + seconds


def test_a_gap_of_lost_samples_degrades_confidence_and_recovers(recording, clean_run):
    t0, t1 = hold_span(recording, 3.0)
    lost = (recording.t >= t0) & (recording.t < t1)
    recognizer = ActivityRecognizer()
    records = replay(recognizer, recording, lost)
    assert recognizer.stats["missing"]["waist"] >= 8
    body = [r for _, r in records if isinstance(r, BodyActivity)]
    before = [r for r in body if t0 - 5 <= r.t < t0]
    during = [r for r in body if t0 + 1.5 <= r.t < t1]   # windows with no samples at all
    after = [r for r in body if t1 + 2 <= r.t < t1 + 6]
    assert during, "the recogniser stopped deciding during the gap"
    confident = np.mean([max(r.posterior.values()) for r in before])
    assert max(max(r.posterior.values()) for r in during) < confident
    assert {r.label for r in during} == {before[-1].label}   # the decision carries on
    assert {r.label for r in after} == {before[-1].label}
    # Records keep their deadline through the gap.
    for arrived, r in records[:-3]:
        assert arrived - r.t <= 1.0
    pairs, _ = score_subject(recording, records, recognizer.config.window_s)
    clean_pairs, _ = score_subject(recording, clean_run[1], recognizer.config.window_s)
    assert accuracy(pairs["body"]) >= accuracy(clean_pairs["body"]) - 0.03
    assert not any(recognizer.stats["asleep"].values())   # loss, not sleep


def test_sleeping_nodes_keep_the_bout_and_its_label(recording, clean_run):
    """Power-managed nodes stop sending after 10 s of stillness (only the host clock's
    ``advance`` ticks then): the bout goes on, with its label and its confidence."""
    from actimap.tools.evaluate import replay_nodes
    from actimap.tools.recognition_data import LOCATIONS, node_asleep
    asleep = {loc: node_asleep(recording.accel[loc]) for loc in LOCATIONS}
    a, b = longest_hold(recording)
    assert asleep["waist"][a:b].mean() > 0.5 and asleep["thigh"][a:b].mean() > 0.5
    recognizer = ActivityRecognizer()
    records = replay_nodes(recognizer, recording, asleep)
    assert recognizer.stats["asleep"]["waist"] > 0
    t_start, t_end = recording.t[a], recording.t[b - 1]
    truth = recording.daily[a]

    def last_inside(recs):
        daily = [r for _, r in recs if isinstance(r, DailyActivity) and t_start <= r.t <= t_end]
        return daily[-1]
    slept, awake = last_inside(records), last_inside(clean_run[1])
    assert slept.label == truth == awake.label
    assert slept.posterior[truth] >= awake.posterior[truth] - 0.05
    # Decisions keep their deadline while the nodes sleep.
    for arrived, r in records[:-3]:
        assert arrived - r.t <= 1.0


def test_losing_the_hand_node_keeps_body_activities(recording):
    """Without the hand no gesture is spotted; daily activities still come, from body
    activity and posture alone, and say so (issue 15's degraded modes)."""
    recognizer = ActivityRecognizer()
    records = []
    from actimap.tools.recognition_data import sample_stream
    for s in sample_stream(recording):
        if s.location != "hand":
            records += recognizer.push(s)
    records += recognizer.flush()
    assert not [r for r in records if isinstance(r, Gesture)]
    daily = [r for r in records if isinstance(r, DailyActivity)]
    assert daily and {r.mode for r in daily} == {"waist+thigh"}
    pairs, _ = score_subject(recording, [(r.t, r) for r in records], recognizer.config.window_s)
    assert accuracy(pairs["body"]) >= 0.95


def sample(t, node_id=1, location="waist"):
    return ImuSample(t=t, node_id=node_id, location=location, accel_mps2=(0.0, 0.0, 9.81),
                     gyro_rps=(0.0, 0.0, 0.0), mag_t=(0.0, 0.0, 0.0), attitude_rad=(0.0, 0.0, 0.0))


def test_bad_and_late_samples_are_counted_not_fatal():
    recognizer = ActivityRecognizer()
    for k in range(200):
        recognizer.push(sample(k * 0.05))
    recognizer.push(sample(math.nan))
    recognizer.push(sample(10.0, node_id=9, location="elbow"))
    recognizer.push(sample(1.0))                        # long after its windows were done
    recognizer.push(sample(10.0, node_id=2, location=""))   # routed by node id: thigh
    assert recognizer.stats["unroutable"] == 2
    assert recognizer.stats["late"] == 1
    assert recognizer._rings["thigh"].t.max() == 10.0


def test_a_long_silence_restarts_the_decoders():
    recognizer = ActivityRecognizer()
    out = []
    for k in range(100):
        for node, loc in ((1, "waist"), (2, "thigh")):
            out += recognizer.push(sample(k * 0.05, node, loc))
    for k in range(100):
        for node, loc in ((1, "waist"), (2, "thigh")):
            out += recognizer.push(sample(120.0 + k * 0.05, node, loc))
    out += recognizer.flush()
    assert recognizer.stats["restarts"] == 1
    times = [r.t for r in out if isinstance(r, BodyActivity)]
    assert any(t > 120.0 for t in times) and len(times) < 60
    assert all(r.label == "standing" for r in out if isinstance(r, BodyActivity))
