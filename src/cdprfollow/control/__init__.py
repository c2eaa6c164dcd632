"""Belief: the controller, its tasks and its laws. It sees measurements only, never the truth.

The array-level laws are importable from here (``cdprfollow.control.gpm_velocity``); the
controller from :mod:`cdprfollow.control.controller` (or ``from cdprfollow import …``).
Nothing in this package imports :mod:`cdprfollow.sim`, :mod:`cdprfollow.study`,
:mod:`cdprfollow.viz` or :mod:`cdprfollow.ros2` (``tests/test_architecture.py``).

Modules: :mod:`~cdprfollow.control.laws` (the prioritised laws), :mod:`~cdprfollow.control.batch`
(the paper's law over a stack of problems), :mod:`~cdprfollow.control.limits` (saturation and
rate limit), :mod:`~cdprfollow.control.estimate` (the per-tick estimate the tasks read),
:mod:`~cdprfollow.control.tasks` and :mod:`~cdprfollow.control.tension` (the tasks),
:mod:`~cdprfollow.control.fusion` (the registry of fusion laws),
:mod:`~cdprfollow.control.baselines`, :mod:`~cdprfollow.control.controller`.
"""

from cdprfollow.control.batch import gpm_velocity_batch
from cdprfollow.control.laws import (DEFAULT_RTOL, classic_gpm_velocity, gpm_velocity,
                                     regulated_error_for, stack_of_tasks, truncated_pinv)
from cdprfollow.control.limits import path_scale, rate_limit, saturate

__all__ = ["DEFAULT_RTOL", "classic_gpm_velocity", "gpm_velocity", "gpm_velocity_batch",
           "path_scale", "rate_limit", "regulated_error_for", "saturate", "stack_of_tasks",
           "truncated_pinv"]
