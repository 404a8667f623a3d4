"""``actimap flash``: the file plan, the mpremote commands, and the one-line failures."""

import json
import os
import subprocess
import sys

import pytest

from actimap.host.cli import main
from tests.mpy import PACKAGE_DIR, REPO, micropython_binary
from actimap.tools import flash

ACTIMAP = [sys.executable, "-m", "actimap.host.cli"]


def _cli(*argv, timeout=60):
    return subprocess.run(ACTIMAP + list(argv), capture_output=True, text=True, cwd=REPO,
                          timeout=timeout)


def test_dry_run_prints_the_file_plan_and_the_mpremote_commands():
    done = _cli("flash", "--port", "/dev/ttyACM7", "--node-id", "3", "--location", "hand",
                "--inactivity-s", "45", "--dry-run")
    assert done.returncode == 0, done.stderr
    out = done.stdout
    for src in sorted((PACKAGE_DIR / "firmware" / "lib").glob("*.py")):
        if src.name == "board_unix.py":
            assert ":lib/board_unix" not in out          # the unix HAL stays on the PC
        else:
            assert ":lib/%s.mpy" % src.stem in out
    for src in sorted((PACKAGE_DIR / "protocol").glob("*.py")):
        assert ":lib/protocol/%s.mpy" % src.stem in out
    assert ":boot.py" in out and ":main.py" in out and ":node_config.json" in out
    config = json.loads(out.splitlines()[1])
    assert config["node_id"] == 3 and config["location"] == "hand"
    assert config["inactivity_s"] == 45 and config["rate_hz"] == 20
    commands = out.split("commands:")[1]
    assert "mpremote connect /dev/ttyACM7 fs cp -r" in commands
    assert commands.strip().endswith("+ reset")


def test_missing_port_is_one_line_and_exit_1(capsys):
    status = main(["flash", "--port", "/dev/ttyNOSUCHBOARD", "--node-id", "1",
                   "--location", "waist"])
    err = capsys.readouterr().err
    assert status == 1
    assert len(err.strip().splitlines()) == 1
    assert "/dev/ttyNOSUCHBOARD" in err


def test_a_board_that_does_not_answer_is_one_line_and_exit_1():
    master, slave = os.openpty()                 # a port with nothing behind it
    try:
        done = _cli("flash", "--port", os.ttyname(slave), "--node-id", "1",
                    "--location", "waist", "--timeout-s", "2")
    finally:
        os.close(master)
        os.close(slave)
    assert done.returncode == 1
    assert len(done.stderr.strip().splitlines()) == 1
    assert "does not answer" in done.stderr


@pytest.mark.parametrize("argv", [["--node-id", "0"], ["--node-id", "300"],
                                  ["--node-id", "1", "--rate-hz", "33"]])
def test_bad_settings_exit_2(argv, capsys):
    status = main(["flash", "--port", "/dev/null", "--location", "waist", *argv])
    assert status == 2


def test_the_compiled_plan_imports_under_micropython(tmp_path):
    plan = flash.file_plan(tmp_path)
    flash._compile(plan)
    compiled = [local for src, local, _ in plan if src is not None and local != src]
    assert compiled and all(p.exists() and p.stat().st_size > 0 for p in compiled)
    # hal picks board_rp2 on a board only; on the unix port load what hal does not reach
    script = ("import vn100_drv, xbee_drv, adxl362_drv, protocol.motion\n"
              "assert vn100_drv.__file__.endswith('.mpy'), vn100_drv.__file__\n"
              "print('ok')\n")
    done = subprocess.run([micropython_binary(), "-c", script], capture_output=True,
                          text=True, timeout=30,
                          env={"MICROPYPATH": ".frozen:" + str(tmp_path / "lib")})
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stdout + done.stderr
    assert not (tmp_path / "lib" / "board_unix.mpy").exists()


def test_a_session_that_fails_after_mpremote_started_copying_says_mid_copy():
    started = "cp /tmp/actimap-flash-x/lib :\n"
    err = flash._no_answer("/dev/ttyACM1", started, "OSError: [Errno 5] Input/output error")
    assert "/dev/ttyACM1 stopped answering mid-copy, at lib" in str(err)
    assert "Errno 5" in str(err) and "\n" not in str(err)
    err = flash._no_answer("/dev/ttyACM1", "", "could not enter raw repl")
    assert "does not answer mpremote (could not enter raw repl)" in str(err)
