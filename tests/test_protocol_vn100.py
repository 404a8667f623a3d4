"""protocol/vn100.py against the manual's numbers and the vectornav-vn200 client.

The manual's checksum examples (hardware.md §1) must reproduce; the CRC must equal
``binascii.crc_hqx``; and the real vectornav-vn200 driver, talking over a pty to a small
responder built on our codec, must accept the replies we build while every command it sends
passes our parser's checksum check.
"""

import binascii
import os
import threading
from array import array

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from actimap.protocol import motion, vn100

# VN-100 UM001 / VN-200 UM004 examples, recomputed in hardware.md §1.
MANUAL_EXAMPLES = [
    ("VNRRG,11", "73"), ("VNERR,03", "72"), ("VNWNV", "57"), ("VNRFS", "5F"),
    ("VNRST", "4D"), ("VNWRG,06,0", "6C"), ("VNRRG,30,2,0,0,0,1,0,1", "6E"),
    ("VNKMD,1", "47"), ("VNRRG,27", "76"), ("VNWRG,06,14", "59"), ("VNKAD,1", "4B"),
    ("VNTAR", "5F"), ("VNRRG,05,115200", "5D"),
    ("VNYPR,+010.071,+000.278,-002.026,T1162704", "2F"),
]


@pytest.mark.parametrize("body,check", MANUAL_EXAMPLES)
def test_manual_checksum_examples_reproduce(body, check):
    assert vn100.command(body) == ("$%s*%s\r\n" % (body, check)).encode()
    assert vn100.parse("$%s*%s" % (body, check)).check_mode == vn100.CHECKSUM8


def test_crc16_check_value_and_binary_residual():
    assert vn100.crc16(b"123456789") == 0x31C3
    packet = vn100.encode_binary({"common": {"time_startup": 1, "yaw_pitch_roll": (1, 2, 3),
                                             "angular_rate": (0, 0, 0), "accel": (0, 0, -9.8)}})
    assert len(packet) == 50          # hardware.md §1: mask 0x0129 -> 44-byte payload
    assert vn100.crc16(packet, 1) == 0


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.binary(max_size=64))
def test_crc16_is_crc_hqx(data):
    assert vn100.crc16(data) == binascii.crc_hqx(data, 0)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.text(alphabet=st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=60))
def test_checksum8_matches_vectornav_client(text):
    from vectornav import VN200
    assert "%02X" % vn100.checksum8(text) == VN200._checksum(text)


def test_errors_are_typed_and_name_the_problem():
    with pytest.raises(vn100.Vn100ChecksumError, match="does not match"):
        vn100.parse(b"$VNRRG,11*74\r\n")
    with pytest.raises(vn100.Vn100FormatError, match="'\\*'"):
        vn100.parse(b"$VNRRG,11\r\n")
    with pytest.raises(vn100.Vn100FormatError, match="hex digits"):
        vn100.parse(b"$VNRRG,11*7\r\n")
    with pytest.raises(vn100.Vn100FormatError, match="start with"):
        vn100.parse(b"garbage")
    with pytest.raises(vn100.Vn100SensorError, match="insufficient baud rate") as err:
        vn100.raise_for_error(vn100.parse(b"$VNERR,0C*XX"))
    assert err.value.code == 12
    assert issubclass(vn100.Vn100ChecksumError, vn100.Vn100Error)
    with pytest.raises(vn100.Vn100FormatError, match="not used on the VN-100"):
        vn100.decode_binary(b"\xfa\x08\x01\x00\x00\x00")


def test_error_codes_hex_or_decimal():
    codes = {"0C": 12, "12": 12, "0A": 10, "10": 10, "03": 3, "3": 3, "FF": 255, "255": 255,
             "0B": 11, "11": 11}
    for text, code in codes.items():
        assert vn100.error_code(vn100.parse(vn100.command("VNERR," + text))) == code, text


def test_ymr_register_values_match_the_manual_layout():
    values = vn100.ymr_register_values((6.38, 0.023, -1.953), (1.064, -0.2531, 3.0614),
                                       (0.005, 0.344, -9.758), (-0.001222, -0.00045, -0.001218))
    assert values == ("+006.380,+000.023,-001.953,+1.0640,-0.2531,+3.0614,+00.005,+00.344,"
                      "-09.758,-0.001222,-0.000450,-0.001218")
    sentence = vn100.parse(vn100.command("VNRRG,27," + values))
    ypr, mag, accel, gyro = vn100.ymr_values(sentence)
    assert ypr == (6.38, 0.023, -1.953) and gyro[0] == -0.001222


def test_ymr_parse_gives_motion_units():
    line = bytearray(vn100.ymr_sentence((90.0, -45.0, 180.0), (0.25, -0.5, 2.5),
                                        (0.0, 0.0, -9.81), (1.0, -2.0, 34.9)))
    out = array("h", [0] * 12)
    assert vn100.parse_ymr_into(line, len(line), out)
    assert list(out) == [9000, -4500, 18000, 0, 0, -1962, 500, -1000, 17450, 2500, -5000, 25000]
    assert motion.SAMPLE_FIELDS[5] == "accel_z" and motion.SAMPLE_FIELDS[9] == "mag_x"


def test_sentence_reader_counts_garbage_and_overflow():
    reader = vn100.SentenceReader()
    good = vn100.command("VNRRG,11")
    lines = reader.feed(b"\xfa\x01noise" + good + b"$VN" + b"A" * 300 + b"\r\n" + good)
    assert lines == [good, good]
    assert reader.overflow == 1
    assert reader.garbage_bytes == 7 + 3 + 300 + 2


# -------------------------------------------------- vectornav-vn200 as a real client

class _Responder(threading.Thread):
    """A minimal VN-100 on a pty built only from our codec: answers register reads."""

    YMR = ((6.38, 0.023, -1.953), (1.064, -0.2531, 3.0614), (0.005, 0.344, -9.758),
           (-0.001222, -0.00045, -0.001218))

    def __init__(self, master):
        super().__init__(daemon=True)
        self.master = master
        self.reader = vn100.SentenceReader()
        self.received = []
        self.stop = threading.Event()

    def reply(self, sentence):
        if sentence.header == "VNRRG" and sentence.fields == ["27"]:
            return vn100.command("VNRRG,27," + vn100.ymr_register_values(*self.YMR))
        if sentence.header == "VNRRG":
            return vn100.command("VNERR,08")
        return vn100.command(",".join([sentence.header] + sentence.fields))  # echo

    def run(self):
        import select
        while not self.stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(self.master, 1024)
            except OSError:
                return
            for line in self.reader.feed(data):
                sentence = vn100.parse(line)    # raises (and the test fails) on a bad check
                self.received.append(sentence)
                os.write(self.master, self.reply(sentence))


@pytest.fixture
def vn100_pty():
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    responder = _Responder(master)
    responder.start()
    yield os.ttyname(slave), responder
    responder.stop.set()
    responder.join(1)
    os.close(master)
    os.close(slave)


def test_vectornav_client_accepts_our_replies(vn100_pty):
    from vectornav import VN200, VN200Error
    path, responder = vn100_pty
    vn = VN200(path, timeout=2.0)
    vn.connect()
    try:
        reading = vn.read_ypr_mag_accel_gyro()
        with pytest.raises(VN200Error) as err:
            vn.read_model_number()
        assert err.value.code == 8
    finally:
        vn.disconnect()
    assert reading["yaw"] == 6.38 and reading["mag_z"] == 3.0614
    assert reading["accel_z"] == -9.758 and reading["gyro_x"] == -0.001222
    headers = [(s.header, s.fields, s.check_mode) for s in responder.received]
    assert headers == [("VNASY", ["0"], vn100.CHECKSUM8), ("VNRRG", ["27"], vn100.CHECKSUM8),
                       ("VNRRG", ["1"], vn100.CHECKSUM8), ("VNASY", ["1"], vn100.CHECKSUM8)]


def test_command_refuses_a_body_that_would_break_the_framing():
    for body in ("VNWRG,06,1*", "VN$RRG", "VNRRG,1\r\n"):
        with pytest.raises(vn100.Vn100FormatError, match="must not contain"):
            vn100.command(body)
