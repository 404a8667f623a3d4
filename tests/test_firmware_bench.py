"""``actimap bench firmware --quick`` reports every figure, each in a plausible range."""

from actimap.host.cli import main


def _value(out, name):
    for line in out.splitlines():
        if line.strip().startswith(name):
            return float(line[len("  ") + 48:].split()[0])
    raise AssertionError("no figure %r in:\n%s" % (name, out))


def test_quick_bench_reports_every_figure(capsys):
    assert main(["bench", "firmware", "--quick"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("firmware:")
    assert 1.0 < _value(out, "node: sample path on the unix port") < 5000.0
    assert _value(out, "node: firmware process CPU per sample") > 0
    # 3 samples per 86-byte batch + 17 bytes of PHY/MAC + an 11-byte ACK = 38 bytes a
    # sample, plus the share of the 10 s heartbeats
    assert 37.0 < _value(out, "node: bytes on air per sample") < 42.0
    assert 28.0 < _value(out, "node: UART bytes per sample") < 40.0
    # 20 Hz / 3 + heartbeats; fewer when a busy machine slows the CPython VN-100 emulator
    assert 2.0 < _value(out, "node: frames per second") < 7.5
    # a wake: the ADXL362 FIFO leaves no gap over one 50 ms sample period from the onset,
    # while the VN-100 takes its ~1 s boot (the gap there would be without the FIFO)
    assert 0.0 < _value(out, "wake: onset-to-data gap") <= 50.0
    assert 900.0 <= _value(out, "wake: latency to the first VN-100 sample") <= 2000.0
    speed_line = [l for l in out.splitlines() if "rig: max speed" in l][0]
    assert "20x: fw" in speed_line
    assert _value(out, "rig: max speed 3 firmware nodes keep up with") in (0.0, 20.0)
