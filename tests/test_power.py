"""``actimap power``: datasheet currents with sources, battery life with and without power
management over a day, and the ratio."""

import pytest

from actimap.host.cli import main
from actimap.tools import power


def test_default_day_table_cites_every_current_and_beats_the_paper(capsys):
    assert main(["power"]) == 0
    out = capsys.readouterr().out
    for current in power.CURRENTS.values():
        assert current.part in out and current.source in out
    assert "24.0 h" in out
    ratio = float(out.split("ratio")[1].split("x")[0])
    assert ratio > 2.8                                 # the paper: 5 h -> 14 h
    result = power.simulate(power.default_trace())
    assert ratio == pytest.approx(result["ratio"], abs=0.01)
    assert 600 / result["without_ma"] == pytest.approx(5.2, abs=0.3)


def test_a_day_of_moving_gains_nothing_and_a_still_day_gains_most(tmp_path):
    moving = power.simulate([("walking", 8 * 3600.0, False)])
    assert moving["ratio"] == pytest.approx(1.0)
    still = power.simulate([("lying", 8 * 3600.0, True)])
    assert still["ratio"] > 10
    # a longer inactivity time keeps the node awake longer
    short = power.simulate(power.default_trace(), inactivity_s=30)
    long_ = power.simulate(power.default_trace(), inactivity_s=300)
    assert short["ratio"] > long_["ratio"] > 1.0


def test_trace_file(tmp_path, capsys):
    trace = tmp_path / "day.csv"
    trace.write_text("activity,duration_s,still\n# night\nlying,28800\nwalking,3600\n"
                     "juggling,600,0\n")
    assert main(["power", "--trace", str(trace)]) == 0
    out = capsys.readouterr().out
    assert "9.2 h" in out and str(trace) in out
    rows = power.load_trace(trace)
    assert rows == [("lying", 28800.0, True), ("walking", 3600.0, False),
                    ("juggling", 600.0, False)]


@pytest.mark.parametrize("text", ["lying,abc\n", "juggling,60\n", "lying,60,maybe\n", ""])
def test_bad_trace_is_one_line_exit_2(tmp_path, capsys, text):
    trace = tmp_path / "bad.csv"
    trace.write_text(text)
    assert main(["power", "--trace", str(trace)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.csv" in err
