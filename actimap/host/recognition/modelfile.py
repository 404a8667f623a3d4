"""Versioned recognition model files: numpy arrays plus a JSON header in one ``.npz``.

Every file carries ``{"kind", "format_version", ...}`` under the key ``__meta__`` (a plain
string array, so loading never unpickles).  A file of the wrong kind, a newer format or a
damaged archive is an :class:`~host.errors.InputError` naming the file and what to do.
Files are written atomically, so an interrupted ``actimap train`` never leaves a torn model.
"""

import io
import json
import os
import zipfile
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from actimap.host.atomic import write_bytes
from actimap.host.errors import InputError

FORMAT_VERSION = 1
#: Where the shipped models live (package data) and what each file is called.
MODEL_DIR = os.path.join(os.path.dirname(__file__), "models")
FILE_NAMES = {"body": "body.npz", "gesture": "gesture.npz", "daily": "daily.npz"}


def model_path(kind: str, folder: str | None = None) -> str:
    return os.path.join(folder or MODEL_DIR, FILE_NAMES[kind])


def save(
    path: str | os.PathLike, kind: str, arrays: Mapping[str, ArrayLike], meta: Mapping[str, Any]
) -> None:
    """Write ``arrays`` (name -> ndarray) and ``meta`` (JSON-able dict) to ``path``."""
    header = dict(meta, kind=kind, format_version=FORMAT_VERSION)
    buffer = io.BytesIO()
    # Any values: numpy's stub checks a **mapping against allow_pickle: bool too
    named: dict[str, Any] = {
        "__meta__": np.array(json.dumps(header, sort_keys=True)),
        **{k: np.asarray(v) for k, v in arrays.items()},
    }
    np.savez_compressed(buffer, **named)
    write_bytes(path, buffer.getvalue())


def load(path: str | os.PathLike, kind: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays dict, meta dict) of a model file of ``kind``; InputError if it is not one."""
    hint = "retrain with `actimap train` or reinstall actimap"
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {k: archive[k] for k in archive.files}
    except FileNotFoundError:
        raise InputError(f"{path}: model file not found; {hint}") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise InputError(f"{path}: not a readable model file ({err}); {hint}") from None
    try:
        meta = json.loads(str(arrays.pop("__meta__")))
    except (KeyError, ValueError):
        raise InputError(f"{path}: model file has no header; {hint}") from None
    if meta.get("kind") != kind:
        raise InputError(f"{path}: holds a {meta.get('kind')!r} model, expected {kind!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise InputError(
            f"{path}: model format {meta.get('format_version')!r}, this actimap "
            f"reads {FORMAT_VERSION}; {hint}"
        )
    return arrays, meta
