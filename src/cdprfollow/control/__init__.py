"""Belief: the controller, its tasks and its laws. It sees measurements only, never the truth.

The array-level laws are importable from here (``cdprfollow.control.gpm_velocity``); the
controller from :mod:`cdprfollow.control.controller` (or ``from cdprfollow import …``).
Nothing in this package imports :mod:`cdprfollow.sim`, :mod:`cdprfollow.study`,
:mod:`cdprfollow.viz` or :mod:`cdprfollow.ros2` (``tests/test_architecture.py``).
"""

from cdprfollow.control.laws import (DEFAULT_RTOL, classic_gpm_velocity, gpm_velocity,
                                     gpm_velocity_batch, rate_limit, saturate, stack_of_tasks,
                                     truncated_pinv)

__all__ = ["DEFAULT_RTOL", "classic_gpm_velocity", "gpm_velocity", "gpm_velocity_batch",
           "rate_limit", "saturate", "stack_of_tasks", "truncated_pinv"]
