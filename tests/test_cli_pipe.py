"""Output piped into a reader that leaves early (``| head``) is no defect: no crash report,
no line on stderr, the status a tool killed by SIGPIPE has."""

import os
import signal
import subprocess
import sys


def test_a_reader_that_leaves_early_is_quiet(tmp_path):
    env = dict(os.environ, ACTIMAP_CRASH_DIR=str(tmp_path / "crashes"))
    reader, writer = os.pipe()
    done = subprocess.Popen([sys.executable, "-c", "import sys; from actimap.host.cli import "
                             "main; sys.exit(main(['paper', 'table5']))"],
                            stdout=writer, stderr=subprocess.PIPE, env=env)
    os.close(writer)
    os.close(reader)                # the reader leaves before the first line is written
    _, stderr = done.communicate(timeout=120)
    assert done.returncode == 128 + signal.SIGPIPE, stderr
    assert stderr == b""
    assert not (tmp_path / "crashes").exists()
