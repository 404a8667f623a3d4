"""Recordings round-trip every input message exactly and survive a torn last line."""

import math

import numpy as np
import pytest

from actimap.host.errors import InputError
from actimap.host.messages import CameraFrame, DailyActivity, ImuSample, LaserScan, Odometry
from actimap.host.recording import Recorder, Recording


def _messages():
    ranges = np.array([0.5, np.inf, -np.inf, np.nan, 5.6], dtype=np.float32)
    image = np.zeros((48, 64, 3), np.uint8)
    image[10:20, 30:40] = (0, 128, 255)
    return [
        ImuSample(1.25, 1, "waist", (0.1, -0.2, 9.81), (0.0, 0.01, -0.02), (2e-5, 0.0, -4e-5),
                  (0.0, 0.1, math.pi), seq=65535, node_t_ms=123456),
        LaserScan(1.3, -2.08, 0.00613, 9.7e-5, 0.1, 0.02, 5.6, ranges),
        Odometry(1.31, 0.5, -0.25, 0.1, v_mps=0.2, w_rps=-0.1),
        CameraFrame(1.4, image),
        DailyActivity(2.0, "eating", t_start=1.0, posterior={"eating": 0.9, "cooking": 0.1}),
    ]


def test_round_trip_is_exact(tmp_path):
    path = tmp_path / "run.jsonl"
    with Recorder(path, {"world": "apartment", "seed": 3}) as rec:
        for message in _messages():
            rec.write(message)
    recording = Recording(path)
    assert recording.header["seed"] == 3
    back = list(recording)
    original = _messages()
    assert back[0] == original[0]
    np.testing.assert_array_equal(back[1].ranges, original[1].ranges)
    assert back[1].ranges.dtype == np.float32 and back[1].angle_min == original[1].angle_min
    assert back[2] == original[2]
    np.testing.assert_array_equal(back[3].image, original[3].image)
    assert back[4] == original[4]
    assert not recording.truncated


def test_torn_last_line_is_read_up_to_the_tear(tmp_path):
    path = tmp_path / "run.jsonl"
    with Recorder(path) as rec:
        for message in _messages():
            rec.write(message)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 40])
    recording = Recording(path)
    back = list(recording)
    assert len(back) == len(_messages()) - 1
    assert recording.truncated


def test_not_a_recording_is_an_input_error(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("hello\n")
    with pytest.raises(InputError, match="notes.txt"):
        Recording(bad)
    with pytest.raises(InputError, match="no such recording"):
        Recording(tmp_path / "missing.jsonl")
