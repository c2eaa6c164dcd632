"""One run, one directory: an exclusive lock, a staging folder, and ``--force`` done first.

A run or a sweep writes into its output directory only while it holds the directory's lock
(``.cdpr-follow.lock``, an advisory ``flock``), so two processes never interleave their files:
the second one stops at once with one line naming the first one's process id. Temporary files
(the MCAP being written, figures being drawn) go into ``.staging/``, which the next writer
empties, so a run killed with SIGKILL leaves no stray temporaries beside its outputs.

``--force`` clears the old run *before* anything new is written — its ``metrics.json`` first,
since that file is what marks a directory as holding a finished run — so a forced run that
fails or is killed never leaves the new log beside the old metrics.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from cdprfollow.errors import OutputError
from cdprfollow.files import STAGING_NAME

LOCK_NAME = ".cdpr-follow.lock"
MARKER_NAME = "metrics.json"
"""The file a finished (or interrupted) run writes last: its presence means "holds a run"."""


def ensure_dir(out_dir: Path, flag: str = "--out") -> Path:
    """Create ``out_dir`` (and its parents); one-line :class:`OutputError` when impossible."""
    out_dir = Path(out_dir)
    if str(out_dir).strip() == "":
        raise OutputError(f"{flag}: expected a directory, got an empty path")
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{flag} {out_dir}: exists and is not a directory")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{flag} {out_dir}: cannot create it ({exc.strerror or exc})") \
            from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise OutputError(f"{flag} {out_dir}: not writable")
    return out_dir


@contextlib.contextmanager
def locked(out_dir: Path, flag: str = "--out") -> Iterator[Path]:
    """Hold the exclusive lock of ``out_dir`` (created) for the block.

    Raises:
        OutputError: another process holds it, or the directory cannot be used.
    """
    out_dir = ensure_dir(out_dir, flag)
    path = out_dir / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise OutputError(f"{flag} {out_dir}: cannot create its lock file "
                          f"({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise OutputError(f"{flag} {out_dir}: cannot lock it ({exc.strerror})") \
                    from None
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            raise OutputError(f"{flag} {out_dir}: another cdpr-follow process (pid {holder}) "
                              f"is writing there; wait for it to finish or choose another "
                              f"directory") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield out_dir
    finally:
        os.close(fd)  # closing the descriptor releases the lock


@contextlib.contextmanager
def staging(out_dir: Path) -> Iterator[Path]:
    """The run's staging folder for temporaries during the block.

    Emptied first of what a killed run left there, and removed after the block.
    """
    folder = Path(out_dir) / STAGING_NAME
    if folder.exists():
        shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def holds_run(out_dir: Path) -> bool:
    """Whether ``out_dir`` holds a finished or interrupted run (its ``metrics.json``)."""
    return (Path(out_dir) / MARKER_NAME).exists()


def clear_run(out_dir: Path) -> None:
    """Remove the previous run's files from ``out_dir`` before a forced run writes any.

    ``metrics.json`` goes first (an atomic unlink), so from that moment the directory no
    longer claims to hold a finished run; then every other regular file (the lock and
    sub-directories are kept). Call it while holding :func:`locked`.
    """
    out_dir = Path(out_dir)
    with contextlib.suppress(FileNotFoundError):
        (out_dir / MARKER_NAME).unlink()
    for entry in out_dir.iterdir():
        if entry.name in (LOCK_NAME, STAGING_NAME) or not entry.is_file():
            continue
        with contextlib.suppress(FileNotFoundError):
            entry.unlink()
