"""Atomic writes of final files (text, bytes, JSON).

A final file (metrics, report, figure) is written to a temporary file in the same directory
and renamed over its destination, so a reader — or a run killed half-way — never sees half a
file: either the old version or the new one.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def _create_temporary(folder: Path, path: Path) -> str:
    """Create an empty ``.{stem}-XXXXXXXX{suffix}`` in ``folder``; return its name.

    Unlike :func:`tempfile.mkstemp` (mode 0600), the file gets the ordinary permissions of
    any file this process creates (0666 less the umask), those ``log.csv`` has.
    """
    for _ in range(100):
        tmp = os.path.join(folder, f".{path.stem}-{secrets.token_hex(4)}{path.suffix}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name in {folder}")


STAGING_NAME = ".staging"
"""Folder of an output directory where temporaries are written (see :func:`atomic_path`)."""


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path; rename it over ``path`` if the block succeeds.

    The temporary file is made in the directory's staging folder (:data:`STAGING_NAME`)
    when it has one — a run's output directory does, and the next run empties it, so a
    process killed mid-write leaves nothing beside the outputs — else beside ``path``. It
    keeps ``path``'s suffix, so writers that choose a format from it (matplotlib's
    ``savefig``) still do.
    """
    path = Path(path)
    staging = path.parent / STAGING_NAME
    folder = staging if staging.is_dir() else path.parent
    tmp = _create_temporary(folder, path)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars as Python numbers and non-finite floats as None (JSON)."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON (NaN/inf as null) to ``path`` atomically."""
    write_text_atomic(path, json.dumps(jsonable(obj), indent=2) + "\n")
