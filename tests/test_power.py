"""``actimap power``: datasheet currents with sources, battery life with and without power
management over a day, and the ratio."""

import pytest

from actimap.host.cli import main
from actimap.tools import power


def test_default_day_table_cites_every_current_and_beats_the_paper(capsys):
    assert main(["power", "--analytic"]) == 0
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
    # moving, only duty cycling the radio and the MCU saves (the VN-100 stays on)
    assert moving["ratio"] == pytest.approx(power.active_ma(duty=False) / power.active_ma())
    assert 1.5 < moving["ratio"] < 2.5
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
    assert main(["power", "--analytic", "--trace", str(trace)]) == 0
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


def test_measured_day_agrees_with_the_model_part_by_part(tmp_path, capsys):
    """The firmware in simulated time over a short trace (a still stretch long enough to
    fall asleep and beat twice, then movement): its measured charge is the model's within
    5 %, and the report has every part."""
    trace = tmp_path / "short.csv"
    trace.write_text("walking,60\nlying,200\nwalking,60\n")
    assert main(["power", "--trace", str(trace)]) == 0
    out = capsys.readouterr().out
    measured = out.split("measured (the firmware")[1]
    assert "model vs measured" in measured
    gap = float(measured.split("model vs measured (with power management):")[1].split("%")[0])
    assert abs(gap) < 5.0
    for part in ("VN-100 total", "XBee 802.15.4 (S1) total", "RP2040 (Pico) total",
                 "ADXL362 total", "pin doze (SM=2)", "light sleep"):
        assert part in measured


def test_measured_seconds_add_up_and_follow_the_firmware():
    """Each part's states cover the stretch exactly; asleep, the VN-100 is off and the
    radio dozes but for its heartbeats."""
    from actimap.tools import power_measured

    seconds = power_measured.measure([(200.0, False), (5.0, True)])
    for part in ("vn100", "xbee", "mcu", "adxl362"):
        total = sum(s for (p, _), s in seconds.items() if p == part)
        assert total == pytest.approx(205.0, abs=1e-6)
    assert 60.0 < seconds[("vn100", "on")] < 70.0          # inactivity_s, then the wake
    assert seconds[("xbee", "doze")] > 180.0
    assert seconds[("adxl362", "measure")] == pytest.approx(205.0)


@pytest.mark.parametrize("flags", [["--inactivity-s", "700"], ["--heartbeat-s", "2.5"]])
def test_measured_flags_the_firmware_cannot_take_are_one_line_exit_2(capsys, flags):
    assert main(["power", *flags]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--analytic" in err
