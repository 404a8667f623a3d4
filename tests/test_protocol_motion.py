"""protocol/motion.py: sizes, scales, descriptive errors and the host's SI / REP-103 view."""

import math
from array import array

import numpy as np
import pytest

from actimap.protocol import motion, vn100, xbee


def _batch(samples, n=None, node_t_ms=1000, period_ms=25):
    samples = array("h", samples)
    n = len(samples) // 12 if n is None else n
    buf = bytearray(motion.MAX_RF_PAYLOAD)
    end = motion.encode_motion_into(buf, 0, 1, motion.LOCATION_THIGH, motion.POWER_ACTIVE, 9,
                                    node_t_ms, period_ms, samples, n)
    return motion.decode(bytes(buf[:end]))


def test_a_full_batch_fits_the_radio():
    assert motion.SAMPLES_PER_BATCH == 3
    full = motion.MOTION_HEADER_BYTES + motion.SAMPLES_PER_BATCH * motion.SAMPLE_BYTES
    assert full <= motion.MAX_RF_PAYLOAD < full + motion.SAMPLE_BYTES
    assert motion.samples_for_payload(100) == 3
    assert motion.samples_for_payload(84) == 2      # ZigBee without fragmentation
    assert motion.samples_for_payload(20) == 0
    # Framed as TX16 in API mode 2 it fits the buffer size the docs give (worst case), and
    # the same bytes come back out.
    payload = bytes([0x7E] * full)
    buf = bytearray(1 + 2 * (full + 8))
    n = xbee.tx16_into(buf, 0x7E, 0x7E7E, 0x7E, payload, full)
    assert n > 2 * full
    assert xbee.FrameReader(True).feed(bytes(buf[:n])) == [xbee.tx16(0x7E, 0x7E7E, payload, 0x7E)]


def test_scales_cover_the_vn100_ranges():
    lsb = motion.SAMPLE_LSB_MICRO
    full_scale = [32767 * v * 1e-6 for v in lsb]
    assert full_scale[0] >= 180                      # degrees
    assert full_scale[3] >= 16 * 9.80665             # +-16 g in m/s^2
    assert full_scale[6] >= math.radians(2000)       # +-2000 deg/s in rad/s
    assert full_scale[9] >= 2.5                      # gauss


def test_encoding_saturates_instead_of_wrapping():
    # Values from a plain list (not an int16 array) are clamped, not wrapped.
    buf = bytearray(motion.MAX_RF_PAYLOAD)
    end = motion.encode_motion_into(buf, 0, 1, 0, 0, 0, 0, 25, [40000, -40000] + [0] * 10, 1)
    assert motion.decode(bytes(buf[:end])).sample(0)[:2] == (32767, -32768)


@pytest.mark.parametrize("payload,message", [
    (b"\x02\x01", "shorter than the 3-byte prefix"),
    (b"\x02\x01\x01" + bytes(11), "version 2"),
    (b"\x01\x07\x01", "unknown payload kind 7"),
    (b"\x01\x01\x01" + bytes(8) + b"\x02" + bytes(2), "says 2 samples"),
    (b"\x01\x01\x01\x05" + bytes(10), "unknown location code 5"),
    (b"\x01\x02\x01" + bytes(40), "status payload has 43 bytes, expected 44"),
    (b"\x01\x03\x01\x01" + bytes(12), "flags byte is 0x01"),
])
def test_bad_payloads_say_what_is_wrong(payload, message):
    with pytest.raises(motion.MotionPayloadError, match=message):
        motion.decode(payload)


def test_decode_config_rejects_other_kinds():
    with pytest.raises(motion.MotionPayloadError, match="expected a config payload"):
        motion.decode_config(motion.NodeStatus().encode())


def _si_of(ypr, mag, accel, gyro, **kw):
    line = bytearray(vn100.ymr_sentence(ypr, mag, accel, gyro))
    sample = array("h", [0] * 12)
    assert vn100.parse_ymr_into(line, len(line), sample)
    return motion.motion_to_si(_batch(sample, **kw))


def test_si_level_sensor_at_rest_facing_north():
    si = _si_of((0, 0, 0), (0.2, 0, 0.4), (0, 0, -9.81), (0, 0, 0))
    np.testing.assert_allclose(si.accel_mps2[0], [0, 0, 9.81], atol=0.005)
    np.testing.assert_allclose(si.attitude_rad[0], [0, 0, math.pi / 2], atol=1e-4)
    # Earth's field points north and down (NED z+) -> FLU: forward and down (z-), in tesla.
    np.testing.assert_allclose(si.mag_t[0], [0.2e-4, 0, -0.4e-4], atol=1e-8)


def test_si_turning_clockwise_seen_from_above_is_negative_yaw_rate():
    # NED body z points down: a clockwise turn (seen from above) is +z in NED, -z in FLU.
    si = _si_of((90, 10, -20), (0, 0, 0), (0, 0, 0), (0.5, 0.25, 1.0))
    np.testing.assert_allclose(si.gyro_rps[0], [0.5, -0.25, -1.0], atol=0.002)
    # Heading east (yaw 90 deg NED) is yaw 0 in ENU; nose-up pitch is negative about FLU y.
    np.testing.assert_allclose(si.attitude_rad[0], [math.radians(-20), math.radians(-10), 0],
                               atol=1e-4)


def test_si_yaw_wraps_and_times_follow_the_period():
    si = _si_of((-90, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), node_t_ms=5000, period_ms=20)
    assert si.attitude_rad[0][2] == pytest.approx(-math.pi, abs=1e-4) or \
        si.attitude_rad[0][2] == pytest.approx(math.pi, abs=1e-4)
    three = motion.motion_to_si(_batch([0] * 36, node_t_ms=5000, period_ms=20))
    np.testing.assert_allclose(three.t_node_s, [5.0, 5.02, 5.04])
    assert three.accel_mps2.shape == (3, 3)


def test_accelerometer_batch_round_trip_sizes_and_errors():
    assert motion.ACCEL_PER_BATCH == 14
    assert motion.samples_for_payload(100, motion.ACCEL_BYTES) == 14
    assert motion.samples_for_payload(84, motion.ACCEL_BYTES) == 11
    values = array("h", [10, -20, -1000] * 14)
    buf = bytearray(motion.MAX_RF_PAYLOAD)
    end = motion.encode_accel_into(buf, 0, 3, motion.LOCATION_HAND, motion.POWER_WAKING, 77,
                                   123456, 50, values, 14)
    assert end == motion.MOTION_HEADER_BYTES + 14 * motion.ACCEL_BYTES <= motion.MAX_RF_PAYLOAD
    batch = motion.decode(bytes(buf[:end]))
    assert isinstance(batch, motion.AccelBatch) and batch.kind == motion.KIND_ACCEL
    assert (batch.node_id, batch.location, batch.power_state, batch.seq, batch.node_t_ms,
            batch.period_ms, batch.count) == (3, 2, 2, 77, 123456, 50, 14)
    assert batch.sample(13) == (10, -20, -1000)
    assert batch.encode() == bytes(buf[:end])
    # the same header as a motion batch, but 6 bytes a sample: lengths are checked by kind
    with pytest.raises(motion.MotionPayloadError, match="accel payload says 14 samples"):
        motion.decode(bytes(buf[:end - 1]))
    motion_header = bytearray(buf[:motion.MOTION_HEADER_BYTES])
    motion_header[1] = motion.KIND_MOTION
    with pytest.raises(motion.MotionPayloadError, match="motion payload says 14"):
        motion.decode(bytes(motion_header) + bytes(buf[motion.MOTION_HEADER_BYTES:end]))
    assert batch != motion.MotionBatch(3, 2, 2, 77, 123456, 50, values)


def test_accelerometer_batch_in_si_is_flu_like_a_motion_batch():
    # a level node at rest, NED: gravity's reaction is -1000 mg on z
    batch = motion.AccelBatch(1, 0, motion.POWER_WAKING, 0, 5000, 50,
                              array("h", [0, 0, -1000, 500, 250, -1000]))
    t, accel = motion.accel_to_si(batch)
    np.testing.assert_allclose(t, [5.0, 5.05])
    np.testing.assert_allclose(accel[0], [0.0, 0.0, 9.80665])
    np.testing.assert_allclose(accel[1], [4.903325, -2.4516625, 9.80665])
    level = _si_of((0, 0, 0), (0, 0, 0), (0, 0, -9.80665), (0, 0, 0))
    np.testing.assert_allclose(level.accel_mps2[0], accel[0], atol=0.005)
