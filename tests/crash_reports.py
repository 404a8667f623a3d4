"""The suite's crash reports: the CLI's last-resort handler writes into the suite's own
temporary folder (``ACTIMAP_CRASH_DIR``, inherited by every ``actimap`` subprocess a test
starts), never the user's state folder or /tmp, and a test during which one appears fails.

A crash report means a defect reached the last resort: an input or device error that
should have been one line of its own, or a bug.  A test that exercises the handler on
purpose points ``ACTIMAP_CRASH_DIR`` at its ``tmp_path`` (monkeypatch), so only reports
nobody expected land here.
"""

import os

import pytest

from actimap.host.cli import CRASH_DIR_ENV


@pytest.fixture(scope="session", autouse=True)
def crash_report_folder(tmp_path_factory):
    """The folder unexpected crash reports go to, for the whole session."""
    folder = tmp_path_factory.mktemp("crash-reports")
    previous = os.environ.get(CRASH_DIR_ENV)
    os.environ[CRASH_DIR_ENV] = str(folder)
    yield folder
    if previous is None:
        os.environ.pop(CRASH_DIR_ENV, None)
    else:
        os.environ[CRASH_DIR_ENV] = previous


@pytest.fixture(autouse=True)
def no_unexpected_crash_report(crash_report_folder):
    """Fail the test that left a crash report, naming what crashed."""
    before = set(os.listdir(crash_report_folder))
    yield
    new = sorted(set(os.listdir(crash_report_folder)) - before)
    if new:
        last = (crash_report_folder / new[0]).read_text(errors="replace").strip().splitlines()
        pytest.fail(f"{len(new)} crash report(s) left by the CLI's last-resort handler, "
                    f"first {crash_report_folder / new[0]}: {last[1] if len(last) > 1 else ''} "
                    f"... {last[-1] if last else ''}", pytrace=False)
