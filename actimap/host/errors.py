"""Errors that reach the user, each with the exit status the CLI contract gives it.

DESIGN §4.1: exit 0 on success, 2 on bad usage or bad input files (with a one-line reason
naming the file/port and what to fix), 1 on runtime failure.  Code anywhere in the host or
tools raises these; ``host.cli`` turns them into that one line and the status.
"""


class ActimapError(Exception):
    """A failure the user can act on; ``str(err)`` is the one line shown."""

    exit_status = 1


class InputError(ActimapError):
    """Bad usage or a bad input file (world, config, model, log): exit status 2."""

    exit_status = 2


class DeviceError(ActimapError):
    """A device or port failed at run time (missing, silent, unplugged): exit status 1."""

    exit_status = 1


class OutputError(ActimapError):
    """An output file or a recording could not be written (a full disk, an I/O error, a
    read-only folder): exit status 1.  The files written before it are kept whole.
    ``reason`` is the system's few words ("No space left on device"), for a progress line
    that has no room for the whole message."""

    exit_status = 1

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason
