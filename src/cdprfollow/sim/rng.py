"""The simulation's random draws come from a NumPy ``Generator`` passed in, never a global."""

from __future__ import annotations

from typing import Any

import numpy as np

from cdprfollow.errors import ModelError


def require_generator(owner: str, rng: Any) -> np.random.Generator:
    """``rng`` if it is a :class:`numpy.random.Generator`.

    Raises:
        ModelError: naming ``owner`` and what to pass instead.
    """
    if not isinstance(rng, np.random.Generator):
        raise ModelError(f"{owner}: rng must be a numpy.random.Generator "
                         f"(np.random.default_rng(seed)), got {type(rng).__name__}")
    return rng
