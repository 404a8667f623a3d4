"""``actimap bench protocol`` still runs end to end and reports every figure it promises."""

import math

from actimap.tools.bench import protocol as bench


def test_quick_bench_reports_host_and_node_figures():
    figures = {f.name: f for f in bench.measure(quick=True)}
    units = sorted(f.unit for f in figures.values())
    assert units == ["MB/s", "frames/s", "samples/s", "µs/batch", "µs/sample", "µs/sample"]
    for figure in figures.values():
        assert math.isfinite(figure.value) and figure.value > 0, figure
