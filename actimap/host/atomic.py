"""Atomic file output: write a temp file beside the target, fsync, then rename over it.

A crash (even SIGKILL) at any point leaves the target absent, the previous complete
version, or the new complete version — never a torn file (DESIGN §4.3).
"""

import os
import tempfile


def _umask():
    """The process umask (read by setting it and putting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Read once, at import: reading it sets it for a moment, which a thread creating a file
#: at that instant would feel.
_UMASK = _umask()


def write_bytes(path, data):
    """Write ``data`` to ``path`` atomically."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp",
                               dir=folder)
    try:
        # mkstemp makes the file 0600; the outputs are maps to share, so give them the mode
        # a plain open() would (0666 less the umask), as map_saver's files have.
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as out:
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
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


def write_text(path, text):
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))
