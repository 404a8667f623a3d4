"""The online recogniser: ImuSample records in, BodyActivity / Gesture / DailyActivity out.

A pure state machine (no I/O, no clock of its own): time is the samples' ``t``.  Samples
of the three nodes go into one short ring buffer per body location.  Windows of
``window_s`` end on a grid every ``hop_s``; a window is processed once the newest sample
seen (from any node) is ``slack_s`` past its end, so samples a radio batch delays still
make it.  Each processed window feeds the body decoder (whose decisions lag at most
``max_delay`` hops), the gesture tracker and the daily filter, so every record comes out
within ``slack_s + max_delay * hop_s`` (+ one sample period) of the end of the window it
describes — under 1 s with the shipped settings.

Radio loss: a window with fewer than ``min_fill`` of its samples counts as missing for
that sensor.  Missing body windows feed the decoder a flat likelihood (the HMM carries the
last decision on with falling confidence), a missing hand window neither opens nor closes
a gesture, and the daily filter only predicts.  A silence longer than ``max_gap_s``
restarts the decoders rather than replaying minutes of nothing.  When every node falls
silent no sample arrives to drive the windows on; ``advance(now)``, called on the host's
clock, keeps them going so decisions still meet the deadline.

Node sleep: a power-managed node stops sending once its acceleration has stayed still for
its inactivity time (``sleep_after_s``, referenced to ``still_mps2``; the ADXL362 wakes it
on motion).  A node that falls silent after being still that long is taken to be asleep,
not lost: its last ``window_s`` of samples stand for every window until it sends again
(the body has not moved, or the node would have woken), so a lying bout keeps its
evidence and its confidence.  Silence after movement is radio loss, as above.  A node's
own report that it went to sleep (``status(NodeStatus)``, power state "sleep") says the
same without waiting for the stillness rule; its next sample ends it.  But a sleeping node
wakes when the body moves: once another body node's window moves by more than the wake
threshold (``wake_mps2``, the ADXL362's activity level) and the sleeper has still not sent
within ``wake_grace_s``, it is taken to be gone (a battery run flat while the wearer sat
still, a node fallen off in bed), not asleep, and the windows are decided without it
(``stats["gone"]`` counts those windows per node).

Degraded modes: each window is decided from the nodes that delivered it (or stand in for
it while asleep) — the body stage from waist + thigh, the waist alone or the thigh alone,
the daily stage with or without the hand — each by the models trained for exactly those
nodes.  So when a node's battery runs out or it falls off, recognition carries on with
what is left, and when it sends again the full models take over from its first window.
``stats["mode"]`` names the nodes the last window used, ``stats["nodes"]`` each node's
state (live, asleep, silent), ``stats["mode_changes"]`` and ``stats["mode_windows"]``
count the switches and the windows per mode; every DailyActivity carries the mode its
evidence came from so the semantic map can weigh it.

Nothing here raises on odd input: late, duplicate or unroutable samples are counted in
``stats`` and dropped.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from actimap.host.messages import BodyActivity, ImuSample, NodeStatus, Record
from actimap.host.recognition import modelfile
from actimap.host.recognition.body import BodyModel
from actimap.host.recognition.daily import DailyModel, UprightReference, bout_postures, window_mode
from actimap.host.recognition.features import (
    BODY_MEAN,
    body_features,
    hand_features,
    hand_frame_vectors,
)
from actimap.host.recognition.gesture import GestureModel
from actimap.host.recognition.vocabulary import BODY_LOCATIONS, DEFAULT_NODE_LOCATIONS, mode_name
from actimap.host.tuning import tunable
from actimap.vocabulary import BODY_ACTIVITIES, LOCATIONS

SAMPLE_PERIOD_S = 0.05  # the nodes sample at 20 Hz (paper §4.1)


def load_models(folder: str | None = None) -> tuple[BodyModel, GestureModel, DailyModel]:
    """(body, gesture, daily) models from ``folder`` (``actimap train``'s output), by
    default the shipped ones in ``host/recognition/models``."""
    return (
        BodyModel.load(modelfile.model_path("body", folder)),
        GestureModel.load(modelfile.model_path("gesture", folder)),
        DailyModel.load(modelfile.model_path("daily", folder)),
    )


@lru_cache(maxsize=1)
def shipped_models() -> tuple[BodyModel, GestureModel, DailyModel]:
    """The shipped (body, gesture, daily) models, loaded once."""
    return load_models()


class _Ring:
    """The last ``capacity`` samples of one location: times (n,) and [accel, gyro] (n, 6)."""

    def __init__(self, capacity) -> None:
        self.t = np.full(capacity, -np.inf)
        self.values = np.zeros((capacity, 6))
        self.capacity = capacity
        self.head = 0

    def push(self, t, accel, gyro) -> None:
        i = self.head
        self.t[i] = t
        row = self.values[i]
        row[0], row[1], row[2] = accel
        row[3], row[4], row[5] = gyro
        self.head = (i + 1) % self.capacity

    def window(self, t0, t1):
        """Samples with t0 <= t < t1, in time order: (accel (n, 3), gyro (n, 3))."""
        inside = (self.t >= t0) & (self.t < t1)
        idx = np.flatnonzero(inside)
        if len(idx) > 1:
            idx = idx[np.argsort(self.t[idx], kind="stable")]
        rows = self.values[idx]
        return rows[:, :3], rows[:, 3:]


@dataclass(frozen=True)
class RecognitionConfig:
    """Tuning of :class:`ActivityRecognizer` (the module docstring says what each does).

    Windows of ``window_s`` every ``hop_s``, decided ``slack_s`` after their end; a window
    with fewer than ``min_fill`` of its samples is missing; a silence over ``max_gap_s``
    restarts the decoders.  Node sleep: ``sleep_after_s`` still (below ``still_mps2``
    peak-to-peak) is the node firmware's inactivity time; ``wake_mps2`` the ADXL362's
    activity level, ``wake_grace_s`` how long a sleeper may take to answer it.  The model
    files are trained on 1 s windows: change ``window_s`` only with models trained for
    it.  A robot config's ``[recognition]`` table may set any field.
    """

    window_s: float = tunable(1.0, 0.1, 10.0)
    hop_s: float = tunable(0.25, 0.05, 10.0)
    slack_s: float = tunable(0.25, 0.0, 10.0)
    min_fill: float = tunable(0.4, 0.0, 1.0)
    max_gap_s: float = tunable(30.0, 1.0, 3600.0)
    sleep_after_s: float = tunable(10.0, 0.0, 3600.0)
    still_mps2: float = tunable(1.47, 0.0, 20.0)
    wake_mps2: float = tunable(2.45, 0.0, 20.0)
    wake_grace_s: float = tunable(5.0, 0.0, 600.0)


class ActivityRecognizer:
    """Recognise body activities, gestures and daily activities from three motion nodes.

    ``push(sample)`` returns the records that sample's arrival completes (often none);
    ``flush()`` ends the stream and returns the rest.  ``node_locations`` maps node ids to
    body locations for samples whose ``location`` is not one of waist/thigh/hand.
    """

    def __init__(
        self,
        body: BodyModel | None = None,
        gesture: GestureModel | None = None,
        daily: DailyModel | None = None,
        node_locations: Mapping[int, str] | None = None,
        config: RecognitionConfig | None = None,
    ) -> None:
        if body is None or gesture is None or daily is None:
            shipped = shipped_models()
            body, gesture, daily = (body or shipped[0], gesture or shipped[1], daily or shipped[2])
        self.body, self.gesture, self.daily = body, gesture, daily
        self.node_locations = dict(
            DEFAULT_NODE_LOCATIONS if node_locations is None else node_locations
        )
        self.config = config = config or RecognitionConfig()
        # A node still this long may sleep; 0.8x: the node's own timer started earlier.
        self._sleep_still_s = 0.8 * config.sleep_after_s
        # per location: [reference acceleration or None, still since, last sample] (s)
        self._still: dict[str, list[Any]] = {loc: [None, -math.inf, -math.inf] for loc in LOCATIONS}
        # host time of a "sleep" NodeStatus
        self._sleep_reported: dict[str, float | None] = dict.fromkeys(LOCATIONS)
        # Per node: the end of the first window, since its last sample, in which another
        # body node moved enough to wake it (None: none yet).
        self._should_wake: dict[str, float | None] = dict.fromkeys(LOCATIONS)
        self.min_samples = max(2, int(round(config.min_fill * config.window_s / SAMPLE_PERIOD_S)))
        capacity = int(4 * (self.config.window_s + self.config.slack_s) / SAMPLE_PERIOD_S) + 16
        self._rings = {loc: _Ring(capacity) for loc in LOCATIONS}
        self.stats: dict[str, Any] = {
            "samples": 0,
            "late": 0,
            "unroutable": 0,
            "windows": 0,
            "missing": {loc: 0 for loc in LOCATIONS},
            "asleep": {loc: 0 for loc in LOCATIONS},
            "gone": {loc: 0 for loc in LOCATIONS},
            "restarts": 0,
            "mode": None,
            "mode_since": None,
            "mode_changes": 0,
            "mode_windows": {},
            "nodes": dict.fromkeys(LOCATIONS, "silent"),
        }
        self._now = -math.inf
        self._next_end: float | None = None
        self._start_decoders()

    @property
    def max_latency_s(self) -> float:
        """Worst-case delay from a window's end to the record describing it."""
        return self.config.slack_s + self.body.max_delay * self.config.hop_s + SAMPLE_PERIOD_S

    def _start_decoders(self) -> None:
        self._viterbi = self.body.decoder()
        self._pending_ends: list[float] = []
        self._gestures = self.gesture.tracker(self.config.window_s, self.config.hop_s)
        self._daily = self.daily.tracker(self.config.window_s)
        self._upright = UprightReference()

    # ----------------------------------------------------------------- input

    def _route(self, message):
        """The body location of a sample's or status's node, or None."""
        if message.location in self._rings:
            return message.location
        loc = self.node_locations.get(message.node_id)
        return loc if loc in self._rings else None

    def status(self, message: NodeStatus) -> None:
        """A node's status report: a "sleep" power state marks it asleep (its last still
        second stands in for it) until it sends a sample again."""
        loc = self._route(message)
        if loc is None:
            self.stats["unroutable"] += 1
        elif message.power_state == "sleep":
            self._sleep_reported[loc] = float(message.t)
        else:
            self._sleep_reported[loc] = None

    def push(self, sample: ImuSample) -> list[Record]:
        loc = self._route(sample)
        t = float(sample.t)
        if loc not in self._rings or not math.isfinite(t):
            self.stats["unroutable"] += 1
            return []
        if self._next_end is not None and t < self._next_end - self.config.window_s:
            self.stats["late"] += 1  # its windows are already processed
            return []
        self.stats["samples"] += 1
        accel = sample.accel_mps2
        self._rings[loc].push(t, accel, sample.gyro_rps)
        self._should_wake[loc] = None
        reported = self._sleep_reported[loc]
        if reported is not None and t > reported:
            self._sleep_reported[loc] = None  # a sample after its sleep report: awake
        still = self._still[loc]
        ref = still[0]
        if (
            ref is None
            or max(abs(accel[0] - ref[0]), abs(accel[1] - ref[1]), abs(accel[2] - ref[2]))
            > self.config.still_mps2
        ):
            still[0], still[1] = (float(accel[0]), float(accel[1]), float(accel[2])), t
        still[2] = max(still[2], t)
        if self._next_end is None:
            self._next_end = (
                math.ceil((t + self.config.window_s) / self.config.hop_s) * self.config.hop_s
            )
        if t <= self._now:
            return []  # stored; windows up to here are already scheduled
        self._now = t
        return self._process_until(t - self.config.slack_s)

    def advance(self, now: float) -> list[Record]:
        """The host clock's tick (seconds, the samples' time base): process windows up to
        ``now - slack_s`` even if no sample arrives, so decisions keep their deadline
        through radio silence.  The agent calls this on a timer; replays need not."""
        now = float(now)
        if self._next_end is None or not now > self._now:
            return []
        self._now = now
        return self._process_until(now - self.config.slack_s)

    def flush(self) -> list[Record]:
        """End of stream: process what is buffered, decide every pending body step."""
        out = self._process_until(self._now)
        out.extend(self._body_records(self._viterbi.flush()))
        return out

    # ----------------------------------------------------------------- windows

    def _process_until(self, horizon):
        out = []
        if self._next_end is None:
            return out
        if horizon - self._next_end > self.config.max_gap_s:
            # A long silence: close what is pending and start over after it.
            out.extend(self._body_records(self._viterbi.flush()))
            self._start_decoders()
            self.stats["restarts"] += 1
            self._next_end = (
                math.ceil((horizon - self.config.window_s) / self.config.hop_s) * self.config.hop_s
                + self.config.window_s
            )
        while self._next_end <= horizon:
            out.extend(self._process_window(self._next_end))
            self._next_end += self.config.hop_s
        return out

    def _process_window(self, end):
        self.stats["windows"] += 1
        # Half a sample period of margin, so clock jitter never moves a sample across.
        t1 = end - SAMPLE_PERIOD_S / 2
        t0 = t1 - self.config.window_s
        data = {}
        nodes = self.stats["nodes"]
        windows = {loc: ring.window(t0, t1) for loc, ring in self._rings.items()}
        moved = any(
            len(windows[loc][0]) >= self.min_samples
            and np.ptp(windows[loc][0], axis=0).max() > self.config.wake_mps2
            for loc in BODY_LOCATIONS
        )
        for loc, ring in self._rings.items():
            accel, gyro = windows[loc]
            nodes[loc] = "live"
            if len(accel) < self.min_samples and self._asleep(loc, t0, end, moved):
                last = self._still[loc][2]
                accel, gyro = ring.window(
                    last - self.config.window_s + SAMPLE_PERIOD_S / 2, last + SAMPLE_PERIOD_S / 2
                )
                self.stats["asleep"][loc] += 1
                nodes[loc] = "asleep"
            if len(accel) >= self.min_samples:
                data[loc] = (accel[None], gyro[None])
            else:
                self.stats["missing"][loc] += 1
                nodes[loc] = "silent"
        self._count_mode(mode_name(data), end)
        feats = {loc: body_features(data[loc][0]) for loc in BODY_LOCATIONS if loc in data}
        feats = {loc: feats[loc] for loc in self.body.subset_of(feats)}
        lik = (
            self.body.likelihood(*(feats.get(loc) for loc in BODY_LOCATIONS))[0]
            if feats
            else np.ones(len(BODY_ACTIVITIES))
        )
        self._pending_ends.append(end)
        out = self._body_records(self._viterbi.step(lik))
        filtered = self._viterbi.filtered[None]

        spot_p = loglik = hand = None
        if "hand" in data:
            accel, gyro = data["hand"]
            hand = hand_features(accel, gyro)
            spot_p = float(self.gesture.spot_probability(hand, filtered)[0])
            loglik = self.gesture.classify_window(hand_frame_vectors(accel[0], gyro[0]))
        out.extend(self._gestures.step(end, spot_p, loglik))

        window = None
        if feats:
            tilt = self._upright.step(
                filtered[0], {loc: f[0, BODY_MEAN] for loc, f in feats.items()}
            )
            hand_part = None if hand is None else (hand, self._gestures.posterior[None], [spot_p])
            if window_mode(feats, hand_part) in self.daily.heads:
                window = (filtered, feats, tilt, hand_part)
        out.extend(self._daily.step(end, int(bout_postures(filtered)[0]), window))
        return out

    def _count_mode(self, mode, end) -> None:
        stats = self.stats
        if mode != stats["mode"]:
            if stats["mode"] is not None:
                stats["mode_changes"] += 1
            stats["mode"], stats["mode_since"] = mode, end
        stats["mode_windows"][mode] = stats["mode_windows"].get(mode, 0) + 1

    def _asleep(self, loc, t0, end, moved) -> bool:
        """The node has been silent since before ``t0`` after staying still long enough,
        or said it went to sleep, and has not missed ``wake_grace_s`` of a body movement
        (``moved``: a body node's window ending at ``end`` moved enough to wake it)."""
        _, since, last = self._still[loc]
        if not (
            last < t0
            and (last - since >= self._sleep_still_s or self._sleep_reported[loc] is not None)
        ):
            return False
        if moved and self._should_wake[loc] is None:
            self._should_wake[loc] = end
        woke = self._should_wake[loc]
        if woke is None or end - woke < self.config.wake_grace_s:
            return True
        self.stats["gone"][loc] += 1
        return False

    def _body_records(self, decisions):
        out = []
        for _, state, post in decisions:
            end = self._pending_ends.pop(0)
            out.append(
                BodyActivity(
                    t=end,
                    label=BODY_ACTIVITIES[state],
                    posterior={n: float(p) for n, p in zip(BODY_ACTIVITIES, post)},
                )
            )
        return out
