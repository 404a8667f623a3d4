"""``actimap train`` with too few activities to train every gesture from (issue 19: bad
input is one line, never a traceback)."""

from types import SimpleNamespace

import numpy as np
import pytest

from actimap.host.errors import InputError
from actimap.host.recognition.vocabulary import ACTIVITY_GESTURE
from actimap.tools.train import train_gesture


def test_days_without_a_gesture_are_one_line_not_an_hmmlearn_error():
    """``train --subjects 2 --steps 6`` drew days in which no one stirred, and hmmlearn,
    given nothing to fit, raised ValueError: an internal error after a minute of training
    (checked now before any fitting)."""
    activity = next(a for a, g in ACTIVITY_GESTURE.items() if g != "stirring")
    day = SimpleNamespace(daily=np.array([activity] * 1000 + ["sleeping"] * 100),
                          accel={"hand": np.zeros((1100, 3))},
                          gyro={"hand": np.zeros((1100, 3))})
    with pytest.raises(InputError, match=r"the subjects' days hold no .*stirring.* gesture "
                                         r"to train from \(too few activities\); give more "
                                         r"--steps or --subjects"):
        train_gesture([day], tables=[], filtered=[], seed=0)
