"""Atomic file output: write a temp file beside the target, fsync, then rename over it.

A crash (even SIGKILL) at any point leaves the target absent, the previous complete
version, or the new complete version — never a torn file (DESIGN §4.3).

A session's outputs are a set (``map.yaml`` names ``map.pgm`` and gives its origin), so
:func:`together` makes a set of writes one step: every file is staged (written and
fsynced under a temp name) before any is renamed into place.  A full disk, an I/O error or
a read-only folder strikes while staging, so a failed write leaves the whole previous set,
not new ``map.yaml`` beside an old ``map.pgm``; renames within a folder need no space.
"""

import contextlib
import contextvars
import os
import tempfile
from typing import Iterator


def _umask():
    """The process umask (read by setting it and putting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Read once, at import: reading it sets it for a moment, which a thread creating a file
#: at that instant would feel.
_UMASK = _umask()

#: The writes staged by the innermost :func:`together` of this thread (or simulated-time
#: process: greenlets have their own context), as (temp path, target path); None outside.
_STAGED: contextvars.ContextVar[list | None] = contextvars.ContextVar("staged", default=None)


def write_fd(fd: int, data: bytes, sync: bool = True) -> None:
    """Every byte of ``data`` into ``fd``, then fsync if ``sync``: the one place where the
    outputs and the recordings reach the disk (so a test can make the disk fill up here)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]
    if sync:
        os.fsync(fd)


def _stage(path: str, data: bytes) -> str:
    """``data`` in a new fsynced temp file beside ``path``; its name.  Nothing is left on
    failure."""
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        # mkstemp makes the file 0600; the outputs are maps to share, so give them the mode
        # a plain open() would (0666 less the umask), as map_saver's files have.
        os.fchmod(fd, 0o666 & ~_UMASK)
        write_fd(fd, data)
    except BaseException:
        os.close(fd)
        _unlink(tmp)
        raise
    os.close(fd)
    return tmp


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _sync_folder(folder: str) -> None:
    """Make the renames in ``folder`` durable (best effort: not every file system can)."""
    try:
        dir_fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


def _commit(staged: list) -> None:
    """Rename every staged temp file over its target; remove the temp files left if a
    rename fails."""
    try:
        for tmp, path in staged:
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in staged:
            _unlink(tmp)
        raise
    for folder in sorted({os.path.dirname(path) for _, path in staged}):
        _sync_folder(folder)


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (at the end of the enclosing :func:`together`,
    if there is one)."""
    path = os.path.abspath(os.fspath(path))
    tmp = _stage(path, data)
    staged = _STAGED.get()
    if staged is not None:
        staged.append((tmp, path))
    else:
        _commit([(tmp, path)])


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def together() -> Iterator[None]:
    """Every :func:`write_bytes` inside the block lands at its end, all of them, or (on any
    exception in the block) none: the temp files are removed and the targets untouched."""
    staged: list = []
    token = _STAGED.set(staged)
    try:
        yield
    except BaseException:
        for tmp, _ in staged:
            _unlink(tmp)
        raise
    finally:
        _STAGED.reset(token)
    _commit(staged)
