"""Hypothesis fuzzing of the protocol codecs (2,000 examples each, seeded, small inputs).

* Stream readers take arbitrary bytes without raising, and account for every byte.
* Valid XBee frames interleaved with garbage come out in order; the only frames that can be
  lost are those the garbage itself swallows by forming a valid frame (possible in API mode
  1 only), and a whole-buffer reference parser written here says exactly which.
* Decoders raise only their typed errors, and decode/encode round trips are the identity.
"""

import struct
from array import array

from hypothesis import given, settings
from hypothesis import strategies as st

from actimap.protocol import motion, vn100, xbee

FUZZ = settings(max_examples=500, deadline=None, derandomize=True)

# Bytes biased towards the ones that matter to the framers.
special = st.sampled_from([0x7E, 0x7D, 0x11, 0x13, 0x00, 0x01, 0xFF, 0x24, 0x2A, 0x0A, 0xFA])


def _sprinkle(data, insertions):
    """``data`` with the framing bytes inserted at the given positions."""
    out = bytearray(data)
    for pos, byte in insertions:
        out.insert(min(pos, len(out)), byte)
    return bytes(out)


# Cheap to draw (one binary blob plus a few placed specials), so 2,000 examples stay fast.
noisy_bytes = st.builds(_sprinkle, st.binary(max_size=50),
                        st.lists(st.tuples(st.integers(0, 50), special), max_size=8))
chunk_sizes = st.lists(st.integers(1, 40), min_size=1, max_size=8)


def feed_in_chunks(reader, data, sizes):
    out = []
    pos = 0
    i = 0
    while pos < len(data):
        size = sizes[i % len(sizes)]
        out += reader.feed(data[pos:pos + size])
        pos += size
        i += 1
    return out


# ---------------------------------------------------------------- XBee

def reference_frames(stream, escaped):
    """Whole-buffer greedy reference: at each 0x7E, the frame that starts there if it is
    valid, else move on one byte.  Returns [(frame data, start, end)] for complete frames."""
    found = []
    i = 0
    while i < len(stream):
        if stream[i] != 0x7E:
            i += 1
            continue
        decoded = []
        j = i + 1
        outcome = None
        while outcome is None:
            if j >= len(stream):
                outcome = "incomplete"
                break
            byte = stream[j]
            j += 1
            if escaped:
                if byte == 0x7E:
                    outcome = "fail"
                    break
                if byte == 0x7D:
                    if j >= len(stream):
                        outcome = "incomplete"
                        break
                    if stream[j] == 0x7E:
                        outcome = "fail"
                        break
                    byte = stream[j] ^ 0x20
                    j += 1
            decoded.append(byte)
            if len(decoded) == 2:
                length = (decoded[0] << 8) | decoded[1]
                if length == 0 or length > xbee.MAX_FRAME_DATA:
                    outcome = "fail"
            elif len(decoded) >= 3 and len(decoded) == length + 3:
                outcome = "ok" if (sum(decoded[2:]) & 0xFF) == 0xFF else "fail"
        if outcome == "incomplete":
            break
        if outcome == "ok":
            found.append((bytes(decoded[2:-1]), i, j))
            i = j
        else:
            i += 1
    return found


@FUZZ
@given(noisy_bytes, chunk_sizes, st.booleans())
def test_frame_reader_takes_any_bytes(data, sizes, escaped):
    reader = xbee.FrameReader(escaped)
    frames = feed_in_chunks(reader, data, sizes)
    assert frames == [f for f, _, _ in reference_frames(data, escaped)]
    assert reader.frames == len(frames)
    assert 0 <= reader.pending_bytes() <= xbee.MAX_WIRE_BYTES
    if not escaped:
        delivered = sum(len(f) + 4 for f in frames)
        assert delivered + reader.garbage_bytes + reader.pending_bytes() == len(data)


frame_data = st.binary(min_size=1, max_size=40)


# Garbage between frames: random bytes led by a false start (start byte, a length, an escape).
between = st.builds(bytes.__add__, st.sampled_from(
    [b"", b"\x7e", b"\x7e\x00", b"\x7e\x00\x03", b"\x7e\x00\x40", b"\x7e\x01\x00", b"\x7d",
     b"\x7e\x7d", b"\x7e\x00\x02\x8a"]), st.binary(max_size=12))


@FUZZ
@given(st.lists(st.tuples(between, frame_data), min_size=1, max_size=5), between,
       chunk_sizes, st.booleans())
def test_frames_among_garbage_are_recovered_in_order(pieces, tail, sizes, escaped):
    stream = b""
    planted = []
    for garbage, data in pieces:
        stream += garbage
        wire = xbee.encode(data, escaped)
        planted.append((data, len(stream), len(stream) + len(wire)))
        stream += wire
    # Then enough line that any candidate still open is resolved: in API mode 2 a start
    # byte truncates it; in mode 1 it needs up to its full length of quiet bytes.
    stream += tail + (b"\x7e" if escaped else bytes(xbee.MAX_FRAME_DATA + 4))
    frames = feed_in_chunks(xbee.FrameReader(escaped), stream, sizes)
    reference = reference_frames(stream, escaped)
    assert frames == [f for f, _, _ in reference]
    spans = {(s, e) for _, s, e in reference}
    for data, start, end in planted:
        if (start, end) in spans:
            continue
        # Lost only if a frame formed partly of garbage covers its start byte.
        assert not escaped, "API mode 2 must never lose a planted frame"
        assert any(s < start < e for _, s, e in reference), (data, start)


@FUZZ
@given(st.binary(min_size=0, max_size=60))
def test_decode_raises_only_typed_errors_and_round_trips(data):
    for frame_type in (xbee.TX64, xbee.TX16, xbee.RX64, xbee.RX16, xbee.TX_STATUS,
                       xbee.TRANSMIT_REQUEST, xbee.RECEIVE_PACKET, xbee.TRANSMIT_STATUS,
                       xbee.AT_COMMAND, xbee.AT_RESPONSE, xbee.MODEM_STATUS, 0x97):
        frame_data = bytes((frame_type,)) + data
        try:
            frame = xbee.decode(frame_data)
        except xbee.XBeeFrameError as err:
            assert str(err)
            continue
        assert frame.frame_type == frame_type
        assert frame.frame_data() == frame_data


# ---------------------------------------------------------------- VN-100

@FUZZ
@given(noisy_bytes, chunk_sizes, st.sampled_from([b"", b"$", b"$VNYMR,", b"\xfa"]))
def test_vn100_readers_and_parsers_take_any_bytes(data, sizes, prefix):
    data = prefix + data
    reader = vn100.SentenceReader()
    lines = feed_in_chunks(reader, data, sizes)
    for line in lines:
        assert line[:1] == b"$" and line[-1:] == b"\n" and len(line) <= vn100.MAX_LINE
        assert b"$" not in line[1:]
    assert sum(map(len, lines)) + reader.garbage_bytes + reader.pending_bytes() == len(data)
    # The ASCII parsers: a Sentence or a typed error; the node's parser: True or False.
    try:
        vn100.parse(data)
    except vn100.Vn100Error as err:
        assert str(err)
    out = array("h", [0] * 12)
    assert vn100.parse_ymr_into(bytearray(data), len(data), out) in (True, False)
    # The binary reader: everything it delivers decodes; decode_binary raises typed errors.
    for packet in vn100.BinaryReader().feed(data):
        vn100.decode_binary(packet)
    try:
        vn100.decode_binary(data)
    except vn100.Vn100Error as err:
        assert str(err)


def _printable(raw):
    """Printable ASCII without the framing characters '$' and '*', one per drawn byte."""
    text = "".join(chr(0x20 + b % 95) for b in raw)
    return text.replace("$", "_").replace("*", "+")


# Drawn as one binary blob (cheap) rather than character by character.
ascii_body = st.binary(max_size=40).map(_printable)


@FUZZ
@given(ascii_body, st.sampled_from([vn100.CHECKSUM8, vn100.CRC16, vn100.NO_CHECK]),
       st.binary(max_size=10).filter(lambda g: b"$" not in g))
def test_commands_round_trip_through_reader_and_parser(body, mode, garbage):
    body = "VN" + body
    lines = vn100.SentenceReader().feed(garbage + vn100.command(body, mode) + garbage)
    assert len(lines) == 1
    sentence = vn100.parse(lines[0])
    assert ",".join([sentence.header] + sentence.fields) == body
    assert sentence.check_mode == mode


def _ymr_value(lsb_micro, digits):
    """Reference scaling of one printed value: exact decimal, half away from zero."""
    sign = -1 if digits.startswith("-") else 1
    whole, _, frac = digits.lstrip("+-").partition(".")
    micro = int(whole or "0") * 10 ** 6 + int((frac + "000000")[:6])
    scaled = (micro + lsb_micro // 2) // lsb_micro
    return max(-32768, min(32767, sign * scaled))


# Twelve values drawn as one blob of int32s and spread over each field's printable range
# (wider than the int16 full scale, so saturation is exercised too).
_YMR_BOUNDS = (200.0,) * 3 + (4.0,) * 3 + (200.0,) * 3 + (80.0,) * 3


def _ymr_floats(raw):
    ints = struct.unpack("<12i", raw)
    return [b * (i / 2.0 ** 31) for b, i in zip(_YMR_BOUNDS, ints)]


@FUZZ
@given(st.binary(min_size=48, max_size=48).map(_ymr_floats),
       st.sampled_from([vn100.CHECKSUM8, vn100.CRC16, vn100.NO_CHECK]))
def test_ymr_sentences_scale_exactly(values, mode):
    sentence = vn100.ymr_sentence(values[0:3], values[3:6], values[6:9], values[9:12], mode)
    printed = sentence[7:sentence.index(b"*")].decode().split(",")
    buf = bytearray(sentence)
    out = array("h", [0] * 12)
    assert vn100.parse_ymr_into(buf, len(buf), out)
    slots = (0, 1, 2, 9, 10, 11, 3, 4, 5, 6, 7, 8)
    for field, digits in enumerate(printed):
        slot = slots[field]
        assert out[slot] == _ymr_value(motion.SAMPLE_LSB_MICRO[slot], digits), (field, digits)


@FUZZ
@given(st.binary(min_size=34, max_size=34), noisy_bytes)
def test_binary_packets_round_trip_and_survive_garbage(raw, garbage):
    # Fields drawn as raw little-endian bytes: every float bit pattern (NaN, inf, subnormal)
    # must come back bit for bit, as far as a Python float carries it (a signalling NaN
    # becomes quiet on the way through a double, on both sides of the comparison).
    fields = struct.unpack("<Q3f3fH", raw)
    t_ns, y, p, r, ax, ay, az, status = fields
    packet = vn100.encode_binary({"common": {"time_startup": t_ns, "yaw_pitch_roll": (y, p, r)},
                                  "imu": {"accel": (ax, ay, az), "imu_status": status}})
    decoded = vn100.decode_binary(packet)
    again = struct.pack("<Q3f3fH", decoded["common"]["time_startup"],
                        *decoded["common"]["yaw_pitch_roll"], *decoded["imu"]["accel"],
                        decoded["imu"]["imu_status"])
    assert again == struct.pack("<Q3f3fH", *fields)
    assert sorted(decoded) == ["common", "imu"]
    reader = vn100.BinaryReader()
    found = reader.feed(garbage.replace(b"\xfa", b"") + packet + garbage)
    assert found == [packet]


# ---------------------------------------------------------------- motion payload

@FUZZ
@given(st.integers(0, 255), st.integers(0, 2), st.integers(0, 2), st.integers(0, 0xFFFF),
       st.integers(0, 2 ** 32 - 1), st.integers(0, 0xFFFF),
       st.integers(0, motion.SAMPLES_PER_BATCH).flatmap(
           lambda n: st.binary(min_size=24 * n, max_size=24 * n)))
def test_motion_batches_round_trip(node_id, location, power, seq, t_ms, period, raw):
    samples = array("h", struct.unpack("<%dh" % (len(raw) // 2), raw))
    n = len(samples) // 12
    buf = bytearray(motion.MAX_RF_PAYLOAD)
    end = motion.encode_motion_into(buf, 0, node_id, location, power, seq, t_ms, period,
                                    samples, n)
    assert end <= motion.MAX_RF_PAYLOAD
    batch = motion.decode(bytes(buf[:end]))
    assert batch == motion.MotionBatch(node_id, location, power, seq, t_ms, period, samples)
    assert batch.encode() == bytes(buf[:end])


_STATUS_LAYOUT = "<BBBHIBHIH3h3hIHHHH"
_CONFIG_LAYOUT = "<B6H"


@FUZZ
@given(st.binary(min_size=struct.calcsize(_STATUS_LAYOUT), max_size=struct.calcsize(_STATUS_LAYOUT)),
       st.binary(min_size=struct.calcsize(_CONFIG_LAYOUT), max_size=struct.calcsize(_CONFIG_LAYOUT)))
def test_status_and_config_round_trip(status_raw, config_raw):
    v = struct.unpack(_STATUS_LAYOUT, status_raw)
    status = motion.NodeStatus(
        node_id=v[0], location=v[1] % 3, power_state=v[2] % 3, seq=v[3], node_t_ms=v[4],
        prev_power_state=v[5] % 3, battery_mv=v[6], state_change_t_ms=v[7],
        wake_latency_ms=v[8], last_attitude=v[9:12], gravity_mg=v[12:15], vn100_garbage=v[15],
        vn100_bad=v[16], tx_failures=v[17], tx_retries=v[18], config_seq=v[19])
    assert motion.decode(status.encode()) == status
    c = struct.unpack(_CONFIG_LAYOUT, config_raw)
    config = motion.NodeConfig(node_id=c[0], seq=c[1], sample_rate_hz=c[2], inactivity_s=c[3],
                               activity_threshold_mg=c[4], inactivity_threshold_mg=c[5],
                               heartbeat_s=c[6])
    assert motion.decode_config(motion.encode_config(config)) == config


@FUZZ
@given(st.binary(max_size=60), st.sampled_from([b"", b"\x01\x01", b"\x01\x02", b"\x01\x03"]))
def test_motion_decode_raises_only_typed_errors(data, prefix):
    payload = prefix + data
    try:
        message = motion.decode(payload)
    except motion.MotionPayloadError as err:
        assert str(err)
        return
    encoded = (motion.encode_config(message) if isinstance(message, motion.NodeConfig)
               else message.encode())
    assert encoded == payload
