"""A wake of the unchanged firmware on the real ``micropython``: the wearer is still, the
node sleeps (VN-100 off), the wearer starts moving at a known world time t0.  The ADXL362
has kept its FIFO in stream mode at 100 Hz, so the host gets samples from before t0 until
the VN-100 streams again, no two more than one sample period (50 ms at 20 Hz) apart
(docs/firmware.md, "Wake").

The rig is ``tools.firmware_wake.wake_rig`` (the same run ``actimap bench firmware``
measures): one node, the XBee network emulator and the real ``XBeeCoordinator`` at the
host end, a person whose VN-100 and ADXL362 views agree.  Times are world seconds; the
node clock is world time on the rig.
"""

import numpy as np
import pytest

from actimap.protocol import motion
from tests.mpy import micropython_binary
from actimap.tools.firmware_wake import G_MPS2, onset_coverage, wake_latencies_ms, wake_rig

#: The firmware on micropython over ptys, on the wall clock: alone under pytest-xdist
#: (tests/parallel.py).
pytestmark = pytest.mark.wall_clock


PERIOD_MS = 50
#: m/s² the accelerometer-only samples may differ from the wearer's motion averaged
#: over their 50 ms window: 2 mg codes, ~1 mg of averaged noise, the hand-over window
#: cut short at the first VN-100 sample.
TOLERANCE_MPS2 = 0.08


@pytest.fixture(scope="module")
def wakes():
    micropython_binary()
    run = wake_rig(2)
    assert run["alive"], run["tail"]
    return run


def _window_mean_flu(person, t_s):
    """The wearer's specific force in the FLU body axes, m/s², averaged as the node does:
    the 100 Hz samples within half a period either side of ``t_s``."""
    times = t_s + np.arange(-0.02, 0.021, 0.01)
    ned = np.mean([person.specific_force_g(t) for t in times], axis=0)
    return ned * np.array([1.0, -1.0, -1.0]) * G_MPS2


def test_no_gap_over_one_sample_period_from_before_the_onset_to_the_vn100(wakes):
    for t0 in wakes["onsets"]:
        cover = onset_coverage(wakes["samples"], t0, PERIOD_MS)
        assert cover is not None, "no VN-100 sample after the onset at %.2f" % t0
        assert cover["max_gap_ms"] <= PERIOD_MS, cover
        # the data reaches back before t0 (1 s before the interrupt, which comes a few
        # hundred ms after t0 on the rig) ...
        assert cover["lead_ms"] is not None and cover["lead_ms"] >= 300, cover
        # ... across a boot that left ~1 s without VN-100 samples
        assert cover["vn_ms"] > 900 and cover["accel_only"] >= 15, cover
        assert 900 <= wake_latencies_ms(wakes["statuses"], t0) <= 2000


def test_accelerometer_only_samples_are_the_wearers_motion_and_say_so(wakes):
    """Each sample is the wearer's motion, averaged over its window, at a moment within
    50 ms of its stamp (a busy rig can stall an SPI read that long: a wrong axis or sign
    is >= 0.25 g off anywhere).  Where the moment is unambiguous (near the shake's zero
    crossings, not at its symmetric peaks) the stamps are typically right to 12 ms: the
    five 10 ms sets of a window centre up to 5 ms off its grid point, the phase of the
    sets is known to about half a set period, the node clock to 1 ms."""
    person = wakes["person"]
    offsets = []
    checked = 0
    for r in wakes["samples"]:
        if not r.accel_only:
            continue
        assert r.gyro_rps == r.mag_t == r.attitude_rad == (0.0, 0.0, 0.0)
        t = r.node_t_ms / 1000.0
        if not any(t0 - 1.0 <= t < t0 + 2.0 for t0 in wakes["onsets"]):
            continue
        got = np.array(r.accel_mps2)
        shifts = np.arange(-0.050, 0.0505, 0.001)
        errors = [np.abs(_window_mean_flu(person, t + d) - got).max() for d in shifts]
        best = int(np.argmin(errors))
        assert errors[best] < TOLERANCE_MPS2, (r.node_t_ms, got, errors[best])
        checked += 1
        moving = any(t0 + 0.05 < t < t0 + 3.0 for t0 in wakes["onsets"])
        if moving and abs(person.shake_g_at(t)) < 0.4 * person.shake_g:
            offsets.append(shifts[best])
    assert checked >= 40 and len(offsets) >= 8
    assert np.median(np.abs(offsets)) * 1000 <= 12.0


def test_the_fifo_stream_hands_over_to_the_vn100_and_the_host_loses_nothing(wakes):
    samples = sorted(wakes["samples"], key=lambda r: r.node_t_ms)
    for t0 in wakes["onsets"]:
        first_vn = next(r for r in samples if not r.accel_only and r.node_t_ms > t0 * 1000)
        later = [r for r in samples if first_vn.node_t_ms <= r.node_t_ms < (t0 + 3.0) * 1000]
        assert later and not any(r.accel_only for r in later)     # VN-100 from then on
        assert any(r.accel_only and r.node_t_ms < t0 * 1000 for r in samples)
    # motion and accelerometer batches share one sequence: no gap, nothing taken for a
    # restart of the node (the backlog reaches 1 s back before the waking status)
    seqs = sorted({r.seq for r in samples})
    assert seqs == list(range(seqs[0], seqs[-1] + 1))
    stats = wakes["stats"]
    assert stats["lost_batches"] == 0 and stats["restarts"] == 0
    assert stats["accel_samples"] == sum(r.accel_only for r in samples) > 0
    states = [s.power_state for _, s in wakes["statuses"]]
    assert states.count(motion.POWER_WAKING) == len(wakes["onsets"])


def test_accelerometer_samples_reach_the_host_while_the_vn100_boots(wakes):
    """Not all at the hand-over: the FIFO is read every 3 sample periods while the VN-100
    boots, so each batch taken after the wake reaches the host within 0.3 s of its newest
    sample and the recogniser can still use it."""
    waking = [s.node_t_ms / 1000.0 for _, s in wakes["statuses"]
              if s.power_state == motion.POWER_WAKING]
    lags = []
    for arrival, batch in wakes["accel_batches"]:
        woke = max(w for w in waking if w <= arrival)
        if batch.node_t_ms / 1000.0 >= woke:
            newest = (batch.node_t_ms + (batch.count - 1) * batch.period_ms) / 1000.0
            lags.append(arrival - newest)
    assert len(lags) >= 2 * len(wakes["onsets"])
    assert max(lags) < 0.3, sorted(lags)[-5:]
