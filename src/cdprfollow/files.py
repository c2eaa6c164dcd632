"""Atomic writes of final files (text, bytes, JSON), and the reader of input text files.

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

from cdprfollow.errors import CdprFollowError, ScenarioError


def read_text(path: str | Path | Any, label: str, *, kind: str = "text file",
              error: type[CdprFollowError] = ScenarioError) -> str:
    """The whole content of a UTF-8 text file, or a one-line error a user can act on.

    Args:
        path: a :class:`~pathlib.Path` (a string is taken as one) or any object with
            ``read_bytes()`` (a package resource).
        label: how the messages name the file (its path, or "built-in scenario acrobot").
        kind: what the file should be, for the messages ("TOML file", "CSV text file").
        error: the error class raised.

    Raises:
        error: ``"{label}: no such file"``, ``"…: is a directory, not a {kind}"``,
            ``"…: cannot read (reason)"`` or ``"…: not a {kind} (not UTF-8 text at byte N: …)"``.
    """
    source = Path(path) if isinstance(path, str) else path
    try:
        raw = source.read_bytes()
    except FileNotFoundError:
        raise error(f"{label}: no such file") from None
    except IsADirectoryError:
        raise error(f"{label}: is a directory, not a {kind}") from None
    except OSError as exc:
        raise error(f"{label}: cannot read ({exc.strerror})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{label}: not a {kind} (not UTF-8 text at byte {exc.start}: "
                    f"{raw[exc.start:exc.start + 1]!r})") from None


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
