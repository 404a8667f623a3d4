"""What an emulator child process is started with, shared by ``actimap emulate`` (cli.py)
and the live rig (rig.py): both spawn children that must run this checkout's code and
keep many small real-time loops on time.  Here rather than in either, so neither imports
the other."""

import os

#: The folder holding the ``actimap`` package (a checkout's root).
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

#: Longest a busy thread keeps the interpreter lock before another may run (s).  Python's
#: default, 5 ms, is more than the Create's stream tolerates at 10x (a frame every 1.5 ms,
#: dropped when two are late): the emulators are many small real-time loops.
SWITCH_INTERVAL_S = 0.0005


def repo_env() -> dict[str, str]:
    """This environment with this checkout first on ``PYTHONPATH``, so a child process
    runs the same code as its parent whatever its working directory."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [REPO] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    return env
