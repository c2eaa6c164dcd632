"""Straight cables on plain arrays: vectors, lengths, unit directions and the rows of A.

The kernel shared by the robot's kinematics (:mod:`cdprfollow.model.cdpr`) and its elastic
statics (:mod:`cdprfollow.model.statics`), so that neither imports the other. Cable *i* runs
straight from its exit point ``a_i`` (F_w) to its anchor ``b_i`` (F_p); with the pose
``(ʷR_p, ʷp)`` (docs/design.md §1)::

    e_i = Rᵀ(p − a_i),   d_i = e_i + b_i,   l_i = ‖d_i‖,   u_i = d_i / l_i   (in F_p)
    A[i] = [u_iᵀ, (b_i × u_i)ᵀ]                                            (paper eq. 14)

Everything here is a pure function of arrays without input checks (the :class:`Cdpr`
methods check), in the spirit of ``spatialmath``'s base layer.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cdprfollow.errors import ModelError
from cdprfollow.model import spatial

Array = NDArray[np.float64]

COINCIDENT_M = 1e-9
"""Two exit points (or two anchors, or an anchor and its exit point) closer than this (m)
are treated as the same point."""


def check_lengths(lengths: Array) -> None:
    """Reject a cable of (nearly) zero length, whose direction is undefined.

    Args:
        lengths: (m,) cable lengths (m).

    Raises:
        ModelError: a length below :data:`COINCIDENT_M`.
    """
    if lengths.min() < COINCIDENT_M:
        i = int(np.argmin(lengths))
        raise ModelError(
            f"Cdpr: the pose puts anchor {i + 1} on its exit point (cable length "
            f"{lengths[i]:.3g} m); the cable direction is undefined there"
        )


def cable_vectors(exit_points: Array, anchors: Array, rotation: Array,
                  position: Array) -> tuple[Array, Array, Array]:
    """Cable vectors in F_p at the pose ``(ʷR_p, ʷp)``.

    Args:
        exit_points: (m, 3) exit points ``a_i`` in F_w (m).
        anchors: (m, 3) anchors ``b_i`` in F_p (m).
        rotation: ʷR_p (3×3).
        position: ʷp (3,), m.

    Returns:
        ``(e, lengths, u)``: ``e_i = Rᵀ(p − a_i)`` (m, 3) in m, the lengths (m,) in m and the
        unit vectors ``u_i`` (m, 3) from each exit point to its anchor, in F_p.

    Raises:
        ModelError: an anchor on its exit point (:func:`check_lengths`).
    """
    e = (position - exit_points) @ rotation  # rows: (p − a_i)ᵀ R = (Rᵀ(p − a_i))ᵀ
    d = e + anchors
    lengths = np.sqrt(np.einsum("ij,ij->i", d, d))
    check_lengths(lengths)
    return e, lengths, d / lengths[:, None]


def row_map(anchors: Array) -> Array:
    """Block-diagonal ``H = diag([I; [b_i]×])`` with ``A.ravel() = H @ u.ravel()`` (eq. 14).

    Args:
        anchors: (m, 3) anchors ``b_i`` in F_p (m).

    Returns:
        H, shape (6m, 3m).
    """
    m = anchors.shape[0]
    h = np.zeros((6 * m, 3 * m))
    for i in range(m):
        h[6 * i : 6 * i + 3, 3 * i : 3 * i + 3] = np.eye(3)
        h[6 * i + 3 : 6 * i + 6, 3 * i : 3 * i + 3] = spatial.skew(anchors[i])
    return h


def jacobian_rows(h: Array, u: Array) -> Array:
    """The matrix A of eq. (14) from the unit vectors ``u_i`` in F_p.

    Args:
        h: the map of :func:`row_map`, (6m, 3m).
        u: (m, 3) unit vectors in F_p.

    Returns:
        A, shape (m, 6): row i is ``[u_iᵀ, (b_i × u_i)ᵀ]``.
    """
    return (h @ u.ravel()).reshape(-1, 6)
