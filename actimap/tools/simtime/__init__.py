"""Simulated time for the emulated rig (DESIGN §5.1): a discrete-event kernel, serial lines
timed by their baud rate, and pyserial's ``sim://`` ports on them.

The rig built on it is :mod:`actimap.tools.simtime.rig`; how it works and which code it
shares with the live (wall-clock) rig is in docs/architecture.md, "Simulated time".
"""

import serial

_PACKAGE = "actimap.tools.simtime"


def install() -> None:
    """Let ``serial.serial_for_url`` open ``sim://NAME`` ports (idempotent)."""
    if _PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(_PACKAGE)
