"""The node's sample path allocates nothing: proved under MicroPython's ``heap_lock()``.

Each script does its set-up (buffers, readers, one warm-up pass) with the heap unlocked, then
runs 1,000 iterations with the heap locked; any allocation raises ``MemoryError``, which
the script reports as a failure (so does a failed check inside a step: raising allocates).
A control case checks that the harness does catch an allocation, so a pass means something.
"""

import pytest

from mpy import run_micropython

HARNESS = """
import micropython
from array import array
from protocol import xbee, vn100, motion

def locked(step, iterations=1000):
    step(0)                      # warm-up: first calls may intern or cache
    micropython.heap_lock()
    try:
        for i in range(iterations):
            step(i)
        ok = True
    except MemoryError:
        ok = False
    micropython.heap_unlock()
    print("RESULT", "ok" if ok else "allocated")
"""

YMR = ("$VNYMR,+006.380,+000.023,-001.953,+1.0640,-0.2531,+3.0614,+00.005,+00.344,"
       "-09.758,-0.001222,-0.000450,-0.001218*67\r\n")

CASES = {
    # Motion payload (3 samples) encoded and framed as TX16 in API mode 2.
    "motion_into_api2_frame": """
samples = array("h", range(-18, 18))
payload = bytearray(motion.MAX_RF_PAYLOAD)
frame = bytearray(1 + 2 * (motion.MAX_RF_PAYLOAD + 8))
def step(i):
    samples[0] = i
    end = motion.encode_motion_into(payload, 0, 1, motion.LOCATION_WAIST, motion.POWER_ACTIVE,
                                    i & 0xFFFF, 1000 + 25 * i, 25, samples,
                                    motion.SAMPLES_PER_BATCH)
    n = xbee.tx16_into(frame, i & 0xFF, 0x0000, 0, payload, end, True)
    assert n > end
locked(step)
""",
    # A $VNYMR line arriving byte by byte, then parsed to a scaled int16 sample.
    "vn100_line_and_ymr_parse": """
line = bytearray(%r)
reader = vn100.SentenceReader()
out = array("h", [0] * 12)
def step(i):
    n = 0
    for b in line:
        n = reader.push(b)
    if not vn100.parse_ymr_into(reader.line, n, out):
        raise ValueError
    if out[0] != 638:
        raise ValueError
locked(step)
""" % YMR.encode(),
    # The same from UART-sized chunks (garbage, then the line split in two) via scan().
    "vn100_scan_chunks_and_ymr_parse": """
chunk = bytearray(b"\\xfa\\x01junk" + %r)
reader = vn100.SentenceReader()
out = array("h", [0] * 12)
half = len(chunk) // 2
def drain(pos, hi, got):
    while pos < hi:
        pos = reader.scan(chunk, pos, hi)
        if reader.ready:
            got = reader.ready
    return got
def step(i):
    got = drain(half, len(chunk), drain(0, half, 0))
    if not vn100.parse_ymr_into(reader.line, got, out) or out[11] != 30614:
        raise ValueError
locked(step)
""" % YMR.encode(),
    # A config frame from the host arriving byte by byte (node receive path), API mode 2.
    "frame_reader_push": """
cfg = bytearray(xbee.encode(xbee.rx16(0x0000, -40, motion.encode_config(motion.NodeConfig(node_id=1))), True))
reader = xbee.FrameReader(True)
status = motion.NodeStatus(node_id=1)
out = bytearray(motion.STATUS_BYTES)
def step(i):
    got = 0
    for b in cfg:
        n = reader.push(b)
        while n:
            got = n
            n = reader.poll()
    if got != 5 + motion.CONFIG_BYTES or reader.frame[0] != xbee.RX16:
        raise ValueError
    status.seq = i
    motion.encode_status_into(out, 0, status)
locked(step)
""",
    "encode_into_generic": """
data = bytearray(b"\\x01\\x7e\\x7d\\x11\\x13" * 10)
buf = bytearray(200)
def step(i):
    data[0] = i & 0xFF
    xbee.encode_into(buf, data, len(data), True)
    xbee.encode_into(buf, data, len(data), False)
locked(step)
""",
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_no_allocation_under_heap_lock(case):
    out = run_micropython(HARNESS + CASES[case])
    assert "RESULT ok" in out, out


def test_harness_detects_an_allocation():
    out = run_micropython(HARNESS + """
def step(i):
    bytearray(4)
locked(step)
""")
    assert "RESULT allocated" in out, out
