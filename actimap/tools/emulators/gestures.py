"""Right-hand gestures of the daily activities, as keyframes and oscillations for a Hold.

Each daily activity is a seeded sequence of hand poses (position relative to the right
shoulder in the trunk frame — x forward, y right, z down, metres — and yaw, pitch, roll of
the hand, radians; pitch 90° points the forearm forward) blended by minimum jerk, plus
rhythmic windows: hand-to-mouth cycles when eating, rubbing at a sink, reach-pull-hold at
a refrigerator, stirring and chopping, holding a book and turning pages, typing and moving
a mouse.  The tempo scales with the subject's ``gesture_speed``; every cycle's timing and
reach is drawn from the step's random generator, so no two cycles are identical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from actimap.tools.emulators.motion import (
    HAND,
    THIGH_PITCH,
    TRUNK_PITCH,
    TRUNK_ROLL,
    YAW,
    Hold,
    Subject,
    Sway,
)

D = math.radians


def _pose(x, y, z, yaw_deg, pitch_deg, roll_deg):
    return np.array([x, y, z, D(yaw_deg), D(pitch_deg), D(roll_deg)])


# Hand poses (shoulder-relative, trunk frame).  Heights follow the furniture: a table or
# desk top sits ~0.32 m below a seated shoulder, a sink or worktop ~0.45 m below a
# standing one, a book is held at chest height.
POSES = {
    "table": _pose(0.36, -0.06, 0.31, -15, 78, -50),
    "mouth": _pose(0.14, -0.16, -0.08, -30, 145, -20),
    "sink": _pose(0.32, -0.12, 0.45, -20, 55, -30),
    "face": _pose(0.16, -0.12, -0.04, -25, 140, 30),
    "handle": _pose(0.42, 0.08, 0.22, 10, 75, 0),
    "door_open": _pose(0.20, 0.42, 0.22, 65, 75, 0),
    "inside": _pose(0.55, -0.05, 0.18, -5, 85, -70),
    "stir": _pose(0.38, -0.08, 0.42, -15, 65, -30),
    "worktop_side": _pose(0.35, 0.32, 0.30, 40, 70, 0),
    "book": _pose(0.28, -0.12, 0.22, -25, 100, -25),
    "page": _pose(0.30, -0.22, 0.20, -10, 100, -95),
    "shelf_reach": _pose(0.38, 0.02, -0.25, 0, 150, 0),
    "keyboard": _pose(0.40, -0.12, 0.33, -12, 84, -85),
    "mouse": _pose(0.40, 0.14, 0.33, 8, 84, -85),
}

# Oscillation shapes: (frequency range Hz, amplitude (6,), phase (6,)).
RHYTHMS = {
    "scoop": ((1.0, 1.6), _pose(0.02, 0.01, 0.01, 0, 8, 10), np.array([0, 1.2, 0, 0, 0.5, 0])),
    "rub": ((2.0, 3.0), _pose(0.0, 0.02, 0.008, 6, 4, 12), np.array([0, 0, 1.6, 0, 1.6, 0.8])),
    "browse": ((0.4, 0.8), _pose(0.03, 0.03, 0.02, 5, 5, 10), np.array([0, 1.6, 0.7, 1.6, 0, 0])),
    "stir": ((0.8, 1.3), _pose(0.04, 0.04, 0.0, 10, 6, 0), np.array([0, 1.571, 0, 1.571, 0, 0])),
    "chop": ((2.5, 3.5), _pose(0.0, 0.0, 0.04, 0, 12, 0), np.zeros(6)),
    "tremor": (
        (4.0, 6.0),
        _pose(0.001, 0.001, 0.001, 0.3, 0.3, 0.3),
        np.array([0, 1, 2, 3, 4, 5.0]),
    ),
    "type": ((5.0, 8.0), _pose(0.0, 0.002, 0.004, 1, 2, 1.5), np.array([0, 0.9, 0, 2.1, 0, 1.3])),
    "mouse": ((0.6, 1.0), _pose(0.02, 0.02, 0.0, 4, 0, 0), np.array([0, 1.571, 0, 0, 0, 0])),
}


class _Plan:
    """Builds keyframes and oscillation windows along one hold of ``duration`` seconds."""

    def __init__(self, rest, duration, rng, tempo):
        self.rest = rest
        self.duration = duration
        self.rng = rng
        self.tempo = tempo
        self.t = [0.0]
        self.poses = [rest]
        self.windows = []

    @property
    def now(self):
        return self.t[-1]

    def span(self, low, high):
        return float(self.rng.uniform(low, high)) / self.tempo

    def fits(self, seconds, reserve=1.5):
        return self.now + seconds + reserve / self.tempo < self.duration

    def move(self, pose, seconds):
        self.t.append(self.now + seconds)
        self.poses.append(np.asarray(pose, float))

    def stay(self, seconds, rhythm=None):
        if rhythm is not None:
            freqs, amp, phase = RHYTHMS[rhythm]
            freq = float(self.rng.uniform(*freqs)) * self.tempo
            scale = float(self.rng.uniform(0.7, 1.2))
            self.windows.append((self.now, self.now + seconds, freq, amp * scale, phase))
        self.move(self.poses[-1], seconds)

    def finish(self):
        """Return to rest exactly at the end of the hold, cutting a cycle that overran."""
        back = min(1.0 / self.tempo, self.duration / 3)
        limit = self.duration - back
        while len(self.t) > 1 and self.t[-1] > limit:
            self.t.pop()
            self.poses.pop()
        self.windows = [
            (t0, min(t1, limit), f, a, ph) for t0, t1, f, a, ph in self.windows if t0 < limit - 0.2
        ]
        if limit > self.now:
            self.move(self.poses[-1], limit - self.now)
        self.move(self.rest, self.duration - self.now)
        return np.array(self.t), np.stack(self.poses)

    def jitter(self, pose, metres=0.03, degrees=8):
        offset = np.concatenate(
            [
                self.rng.uniform(-metres, metres, 3),
                np.radians(self.rng.uniform(-degrees, degrees, 3)),
            ]
        )
        return np.asarray(pose, float) + offset


def _eating(p):
    p.move(p.jitter(POSES["table"]), p.span(0.8, 1.2))
    table = p.poses[-1]
    while p.fits(6.0):
        p.stay(p.span(1.5, 4.5), "scoop")
        p.move(p.jitter(POSES["mouth"], 0.02, 6), p.span(0.8, 1.3))
        p.stay(p.span(0.4, 1.0))
        p.move(table, p.span(0.8, 1.3))


def _using_sink(p):
    p.move(POSES["sink"], p.span(0.7, 1.0))
    while p.fits(5.0):
        p.stay(p.span(2.5, 7.0), "rub")
        if p.rng.random() < 0.3:
            p.move(p.jitter(POSES["face"], 0.02, 5), p.span(0.6, 0.9))
            p.stay(p.span(0.4, 0.8), "rub")
            p.move(POSES["sink"], p.span(0.6, 0.9))
        else:
            p.move(p.jitter(POSES["sink"], 0.05, 10), p.span(0.4, 0.7))
            p.stay(p.span(0.8, 2.0))


def _opening_fridge(p):
    while p.fits(9.0):
        p.move(p.jitter(POSES["handle"], 0.02, 5), p.span(0.7, 1.0))
        p.move(p.jitter(POSES["door_open"], 0.04, 8), p.span(1.0, 1.5))
        p.stay(p.span(0.5, 1.5))
        p.move(p.jitter(POSES["inside"]), p.span(0.8, 1.2))
        p.stay(p.span(1.0, 3.0), "browse")
        p.move(POSES["door_open"], p.span(0.8, 1.2))
        p.move(POSES["handle"], p.span(0.8, 1.1))
        p.move(p.rest, p.span(0.7, 1.0))
        p.stay(p.span(1.5, 4.0))


def _cooking(p):
    p.move(POSES["stir"], p.span(0.8, 1.2))
    while p.fits(4.0):
        choice = p.rng.random()
        if choice < 0.55:
            p.stay(p.span(4.0, 12.0), "stir")
        elif choice < 0.85:
            p.stay(p.span(2.5, 7.0), "chop")
        else:
            p.move(p.jitter(POSES["worktop_side"]), p.span(0.6, 1.0))
            p.stay(p.span(0.4, 1.0))
            p.move(POSES["stir"], p.span(0.6, 1.0))


def _reading(p, standing):
    p.move(POSES["book"], p.span(1.0, 1.4))
    while p.fits(4.0):
        p.stay(p.span(6.0, 20.0), "tremor")
        if standing and p.rng.random() < 0.15:
            p.move(p.jitter(POSES["shelf_reach"]), p.span(0.9, 1.2))
            p.stay(p.span(0.6, 1.2))
            p.move(POSES["book"], p.span(0.9, 1.2))
        else:
            p.move(p.jitter(POSES["page"], 0.02, 8), p.span(0.4, 0.6))
            p.move(POSES["book"], p.span(0.4, 0.6))


def _using_computer(p):
    p.move(POSES["keyboard"], p.span(0.8, 1.2))
    while p.fits(4.0):
        if p.rng.random() < 0.7:
            p.stay(p.span(3.0, 10.0), "type")
        else:
            p.move(p.jitter(POSES["mouse"], 0.02, 5), p.span(0.5, 0.8))
            p.stay(p.span(2.0, 6.0), "mouse")
            p.move(POSES["keyboard"], p.span(0.5, 0.8))


def _resting(p):
    """Sitting or lying: the hand rests, shifting now and then."""
    while p.fits(8.0):
        p.stay(p.span(4.0, 15.0))
        p.move(p.jitter(p.rest, 0.05, 15), p.span(0.8, 1.4))
        p.stay(p.span(1.5, 5.0))
        p.move(p.rest, p.span(0.8, 1.4))


def hold(
    activity: str,
    subject: Subject,
    pose: np.ndarray | Sequence[float],
    duration: float,
    rng: np.random.Generator,
    standing: bool = True,
) -> Hold:
    """The :class:`~tools.emulators.motion.Hold` of ``activity`` in ``pose`` for a while."""
    plan = _Plan(np.asarray(pose, float)[HAND], float(duration), rng, subject.gesture_speed)
    if activity == "eating":
        _eating(plan)
    elif activity == "using_sink":
        _using_sink(plan)
    elif activity == "opening_fridge":
        _opening_fridge(plan)
    elif activity == "cooking":
        _cooking(plan)
    elif activity == "reading":
        _reading(plan, standing)
    elif activity == "using_computer":
        _using_computer(plan)
    else:
        _resting(plan)
    keys = plan.finish()
    sway = Sway(
        rng,
        duration,
        {
            TRUNK_PITCH: D(0.6),
            TRUNK_ROLL: D(0.4),
            YAW: D(1.0),
            THIGH_PITCH: D(0.3 if standing else 0.8),
        },
    )
    return Hold(pose, duration, keys=keys, oscillations=plan.windows, sway=sway)
