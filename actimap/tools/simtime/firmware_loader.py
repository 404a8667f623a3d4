"""The node firmware's own source, loaded into this CPython process once per node.

On a Pico the firmware's modules are top-level names (``import hal``, ``import vn100_drv``,
``from protocol import motion``, ``from micropython import const``) in one interpreter
per node.  In simulated time the three nodes of a rig run in this one process, so each
node gets a fresh copy of ``firmware/lib/{adxl362_drv,vn100_drv,xbee_drv,node}.py``: the
files' code, executed into new module objects that are never put in ``sys.modules``.
Their ``import`` statements are resolved by an ``__import__`` of their own (set through
each module's ``__builtins__``), which maps

* ``hal`` to the board module given (the simulation board, :mod:`.board`),
* ``vn100_drv``, ``xbee_drv``, ``adxl362_drv`` to this node's copies,
* ``protocol`` to :mod:`actimap.protocol` (the codecs keep no module state),
* ``micropython`` to the CPython stand-in the live rig's CPython fallback uses,

and leaves every other name (``array``, ``json``) to Python.  Nothing in the files is
changed, and no node sees another's module globals.  Tracebacks name the real files.
"""

from __future__ import annotations

import builtins
import functools
import importlib
import types
from pathlib import Path
from typing import NamedTuple

from actimap.tools.emulators.node import _SHIM as MICROPYTHON_SHIM
from actimap.tools.emulators.node import FIRMWARE

LIB = FIRMWARE / "lib"
#: the modules a node runs, each after those it imports
MODULES = ("adxl362_drv", "vn100_drv", "xbee_drv", "node")


class Firmware(NamedTuple):
    """One node's private copy of the firmware modules."""

    adxl362_drv: types.ModuleType
    vn100_drv: types.ModuleType
    xbee_drv: types.ModuleType
    node: types.ModuleType


@functools.lru_cache(maxsize=None)
def _code(path: Path) -> types.CodeType:
    """A firmware file compiled once per process (the copies differ in globals only)."""
    return compile(path.read_text(), str(path), "exec")


def _shim() -> types.ModuleType:
    module = types.ModuleType("micropython", "CPython stand-in for MicroPython's module")
    exec(compile(MICROPYTHON_SHIM, "micropython", "exec"), module.__dict__)
    return module


def load_firmware(hal: types.ModuleType) -> Firmware:
    """A fresh copy of the node firmware whose ``import hal`` is ``hal``."""
    names: dict[str, types.ModuleType] = {
        "hal": hal,
        "protocol": importlib.import_module("actimap.protocol"),
        "micropython": _shim(),
    }
    real_import = builtins.__import__

    def firmware_import(name, globals=None, locals=None, fromlist=(), level=0):
        module = names.get(name) if level == 0 else None
        if module is None:
            return real_import(name, globals, locals, fromlist, level)
        for attr in fromlist or ():
            if name == "protocol" and not hasattr(module, attr):  # a codec submodule
                importlib.import_module("actimap.protocol." + attr)
        return module

    own_builtins = dict(builtins.__dict__, __import__=firmware_import)
    for name in MODULES:
        path = LIB / (name + ".py")
        module = types.ModuleType(name)
        module.__file__ = str(path)
        module.__dict__["__builtins__"] = own_builtins
        exec(_code(path), module.__dict__)
        names[name] = module
    return Firmware(*(names[name] for name in MODULES))
