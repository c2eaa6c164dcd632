"""Exception hierarchy of cdpr-follow.

Every error raised on purpose by the library derives from :class:`CdprFollowError`, so a
caller can catch them all at once; the subclasses say which part of the input or of the
physics is at fault. Messages name what was expected and what was given.
"""

from __future__ import annotations

import math


class CdprFollowError(Exception):
    """Base class of every error raised by cdpr-follow on purpose."""


class ScenarioError(CdprFollowError, ValueError):
    """A scenario file or override is invalid (the message names the field path)."""


class ModelError(CdprFollowError, ValueError):
    """A robot, sensor or surface model was built from inconsistent data."""


class ConvergenceError(CdprFollowError, RuntimeError):
    """A numerical solver (forward kinematics, elastic statics) did not converge."""


class InfeasibleError(CdprFollowError, RuntimeError):
    """A pose or path cannot be held with cable tensions within their limits."""


class OutputError(CdprFollowError, OSError):
    """An output directory cannot be used: another process writes there, it is not a
    directory, or it cannot be written (the message names the directory and what to do)."""


class RunInterrupted(KeyboardInterrupt):
    """A run was stopped by SIGINT or SIGTERM; what it had written is kept.

    Like :class:`KeyboardInterrupt` it is not an :class:`Exception`, so no ``except
    Exception`` (nor the controller's handling of :class:`CdprFollowError`) swallows it.

    Attributes:
        signal_number: the signal received.
        signal_name: its name (``"SIGINT"``, ``"SIGTERM"``).
    """

    def __init__(self, signal_number: int, signal_name: str) -> None:
        super().__init__(f"interrupted by {signal_name}")
        self.signal_number = signal_number
        self.signal_name = signal_name


def require_finite_fields(owner: object, names: tuple[str, ...], *, positive: bool) -> None:
    """Raise :class:`ModelError` unless each named attribute of ``owner`` is finite and > 0
    (``positive``) or ≥ 0; the message names ``Class.field``, the bound and the value."""
    cls = type(owner).__name__
    for name in names:
        value = getattr(owner, name)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
            and math.isfinite(value) and (value > 0 if positive else value >= 0)
        if not ok:
            bound = "> 0" if positive else "≥ 0"
            raise ModelError(f"{cls}.{name}: expected a finite value {bound}, got {value!r}")
