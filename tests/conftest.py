"""Suite-wide setup: the venv's console scripts (``actimap``, ``micropython``, ``mpy-cross``)
are found even when the suite runs as ``.venv/bin/python -m pytest`` without activating the
venv, which is exactly how the README and CI run it."""
import compileall
import os
import sys
from pathlib import Path

# One thread per worker for OpenBLAS and OpenMP (numpy, scikit-learn's k-means), here and in
# every process a test starts: the suite already keeps both cores busy (-n 2), and idle
# pool threads spin while they wait — the watch check's k-means took 15.4 s of CPU on two
# threads, 4.4 s on one, with the same result.  Set before anything imports numpy.
for _pool in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_pool, "1")

# Bytecode for the package, once, before any test starts a Python process: where the shell
# sets PYTHONDONTWRITEBYTECODE (this VM does), every `actimap` a test starts would compile the
# ~115 modules it imports afresh (0.4 s of CPU a run of `actimap run`; reading bytecode is
# still allowed).  Up-to-date files are skipped, so the workers' calls cost next to nothing.
compileall.compile_dir(Path(__file__).resolve().parent.parent / "actimap", quiet=1)

_BIN = str(Path(sys.executable).parent)
if _BIN not in os.environ.get("PATH", "").split(os.pathsep):
    os.environ["PATH"] = _BIN + os.pathsep + os.environ.get("PATH", "")

# Crash reports into the suite's own folder; a test that leaves one fails (crash_reports.py).
from crash_reports import crash_report_folder, no_unexpected_crash_report  # noqa: E402,F401

# Two workers; wall-clock tests alone, modules together, the heaviest first (parallel.py).
from parallel import (pytest_collection_modifyitems, pytest_configure,  # noqa: E402,F401
                      pytest_runtest_protocol)
