"""Same bytes on both interpreters: the shared vectors under CPython and real MicroPython.

``protocol_vectors/run_vectors.py`` encodes and decodes every vector and prints the results;
here it runs in-process (CPython) and under the ``micropython`` binary, and the two result
sets must be identical, match the manual/Digi values in each case's ``expect``, and match
the recorded ``expected.json`` (the wire format is a contract: changing it means
regenerating that file on purpose).
"""

import json
import sys
from pathlib import Path

import pytest

from mpy import PACKAGE_DIR, run_micropython

VECTORS_DIR = Path(__file__).resolve().parent / "protocol_vectors"
sys.path.insert(0, str(VECTORS_DIR))
import run_vectors  # noqa: E402  (lives beside the vectors so MicroPython can import it too)

VECTORS = json.loads((VECTORS_DIR / "vectors.json").read_text())
GROUPS = [g for g in VECTORS if g != "about"]


@pytest.fixture(scope="module")
def cpython_results():
    return json.loads(json.dumps(run_vectors.run(VECTORS)))


@pytest.fixture(scope="module")
def micropython_results():
    out = run_micropython("import run_vectors\nrun_vectors.main(%r)\n"
                          % str(VECTORS_DIR / "vectors.json"),
                          paths=[PACKAGE_DIR, VECTORS_DIR])
    return json.loads(out)


@pytest.mark.parametrize("group", GROUPS)
def test_micropython_matches_cpython(group, cpython_results, micropython_results):
    for i, (c, m) in enumerate(zip(cpython_results[group], micropython_results[group])):
        assert c == m, "%s[%d] differs between CPython and MicroPython" % (group, i)
    assert len(cpython_results[group]) == len(micropython_results[group]) == len(VECTORS[group])


@pytest.mark.parametrize("group", GROUPS)
def test_results_match_the_manual_values(group, cpython_results):
    checked = 0
    for i, case in enumerate(VECTORS[group]):
        for key, want in case.get("expect", {}).items():
            assert cpython_results[group][i].get(key) == want, (group, i, key)
            checked += 1
    for i, result in enumerate(cpython_results[group]):
        # Every self-check a runner makes (round trips, reader recovery, byte-wise feeding,
        # payload fits the radio) must hold.
        for key in ("round_trip", "read1", "read2", "encode_into_same", "bytewise_same",
                    "fits", "parsed"):
            if key in result:
                assert result[key] is True, (group, i, key)


def test_results_match_recorded_wire_format(cpython_results):
    recorded = json.loads((VECTORS_DIR / "expected.json").read_text())
    assert cpython_results == recorded
