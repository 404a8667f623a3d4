"""The ``actimap`` entry point: installed, versioned, and honest about usage errors."""

import subprocess
import sys

from actimap.host import __version__
from actimap.host.cli import main


def test_version_is_printed(capsys):
    try:
        main(["--version"])
    except SystemExit as done:
        assert done.code == 0
    assert capsys.readouterr().out.strip() == f"actimap {__version__}"


def test_console_script_help_lists_verbs():
    out = subprocess.run(["actimap", "--help"], capture_output=True, text=True, check=True).stdout
    assert "usage: actimap" in out
    assert "bench" in out


def test_no_verb_is_a_usage_error(capsys):
    assert main([]) == 2


def test_module_entry_runs():
    out = subprocess.run([sys.executable, "-m", "actimap.host.cli", "--version"], capture_output=True,
                         text=True, check=True).stdout
    assert __version__ in out
