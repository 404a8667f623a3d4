"""protocol/scip.py: the SCIP 2.0 codec the driver and the URG-04LX emulator share gives
the same bytes under MicroPython as under CPython, and its parts invert each other."""

import numpy as np

from actimap.protocol import scip
from mpy import run_micropython

#: Each expression is printed by both interpreters; the outputs must match line for line.
EXPRESSIONS = [
    'scip.ScanRequest(44, 725, 1, "MD").line()',
    'scip.ScanRequest(44, 725, 3, "GS").line()',
    'scip.ScanRequest(0, 768, 2, "MS", 1, 5).echo_prefix()',
    'scip.ScanRequest(44, 725, 3, "MD").points',
    'scip.parse_scan_params(b"0044072501000", True, 768)',
    'scip.parse_scan_params(b"0044072501", False, 768)',
    'scip.parse_scan_params(b"004407250", False, 768)',
    'scip.parse_scan_params(b"00x4072501", False, 768)',
    'scip.parse_scan_params(b"0044999901", False, 768)',
    'scip.parse_scan_params(b"0725004401", False, 768)',
    'scip.parse_scan_params(b"00440725010x0", True, 768)',
    'scip.encode_int(0xFFFFFF, 4)',
    'scip.decode_int(b"0N90")',
    'scip.data_lines(bytes(range(48, 48 + 64)) * 2 + b"012")',
    'scip.info_line("DMIN", 20) + scip.status_line(b"00")',
    'sorted(scip.parse_info([b"DMIN:20;4", b"DMAX:5600;" , b"AMIN:44;X"]).items())',
    'scip.decode_block(BLOCK, scip.ScanRequest(44, 47, 1, "MD"))',
    'scip.decode_block(BLOCK[:-1] + b"!", scip.ScanRequest(44, 47, 1, "MD"))',
    'scip.decode_block(b"MD0044004701000\\n0Ee", scip.ScanRequest(44, 47, 1, "MD"))',
    'scip.decode_block(b"MD0044004701000\\n0E\\x40", scip.ScanRequest(44, 47, 1, "MD"))',
]

#: An MD reply for steps 44..47 (values 5, 20, 4095, 262143), timestamp 77 ms.
SETUP = """from protocol import scip
stamp = scip.encode_int(77, 4)
data = b"".join(scip.encode_int(v, 3) for v in (5, 20, 4095, 262143))
BLOCK = (b"MD0044004701000\\n" + scip.status_line(scip.STATUS_STREAM) + stamp
         + scip.scip_sum(stamp) + scip.LF + scip.data_lines(data)[:-1])
"""


def _outputs(runner):
    script = SETUP + "".join(f"print(repr({e}))\n" for e in EXPRESSIONS)
    return runner(script).splitlines()


def test_micropython_gives_the_same_bytes():
    def cpython(script):
        lines = []
        namespace = {"print": lambda text: lines.append(text)}
        exec(script.replace("from protocol import scip", ""), {**namespace, "scip": scip})
        return "\n".join(lines)

    expected = _outputs(cpython)
    assert len(expected) == len(EXPRESSIONS)
    assert _outputs(run_micropython) == expected
    assert expected[0] == "b'MD0044072501000'" and expected[4] == "(44, 725, 1, 0, 0)"
    assert [expected[i] for i in range(6, 11)] == ["b'0C'", "b'01'", "b'04'", "b'05'", "b'07'"]
    assert expected[16].startswith("(77, b'")
    assert expected[17:] == ["(None, 'garbled')", "(None, 'status 0E')", "(None, 'garbled')"]


def test_values_round_trip_through_the_numpy_helpers():
    values = np.array([0, 1, 19, 20, 5600, 4095, 262143])
    for chars in (2, 3):
        kept = values[values < (1 << (6 * chars))]
        encoded = scip.encode_values(kept, chars)
        assert encoded == b"".join(scip.encode_int(int(v), chars) for v in kept)
        assert scip.decode_values(encoded, chars).tolist() == kept.tolist()
