"""The per-tick estimate every task reads: one camera pose, one Â, one SVD (docs/design.md §4).

:func:`build_estimate` is called once per control tick by
:class:`~cdprfollow.control.controller.SurfaceFollowingController`; the tasks
(:mod:`cdprfollow.control.tasks`, :mod:`cdprfollow.control.tension`) and the fusion laws
(:mod:`cdprfollow.control.fusion`) take their errors and Jacobians from the frozen
:class:`Estimate` it returns, so that they all see the same pose, the same Â and the same
truncation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesvd as _dgesvd

from cdprfollow.control.trajectory import Waypoint
from cdprfollow.errors import ConvergenceError
from cdprfollow.model import spatial
from cdprfollow.model.cdpr import Cdpr

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """What the controller believes at one tick (measurements and the quantities built on them).

    Attributes:
        time: controller clock (s).
        pose: ʷT̂_p, the platform pose from the camera (4×4).
        a: Â = A(ʷT̂_p), the forward Jacobian of eq. (14), (m, 6).
        a_pinv: Â⁺, its truncated pseudo-inverse, (6, m).
        kernel: N̂, an orthonormal basis of ker(Âᵀ), (m, m − rank): the self-stress directions,
            and the null space of every task Jacobian L Â⁺.
        rank: numerical rank of Â (singular values above rtol·σ_max).
        singular_values: of Â, decreasing, (6,).
        distances: the distance readings the monitor holds (m), (n,).
        usable: mask of the distance sensors in use, (n,).
        waypoint: the current waypoint (s* above the path, or the held pose).
        desired_pose: ʷT_p* of the waypoint (4×4).
        phase: the controller's phase at this tick (``"path"``, ``"hold"``, …).
        tensions: measured cable tensions (N), (m,), or None.
        cable_lengths: winch encoder readings (m), (m,), or None.
    """

    time: float
    pose: Array
    a: Array
    a_pinv: Array
    kernel: Array
    rank: int
    singular_values: Array
    distances: Array
    usable: Array
    waypoint: Waypoint
    desired_pose: Array
    phase: str
    tensions: Array | None = None
    cable_lengths: Array | None = None


def forward_jacobian(anchors: Array, u_p: Array) -> Array:
    """A of eq. (14) from the cable directions in F_p: rows [u_iᵀ, (b_i × u_i)ᵀ], (m, 6).

    Args:
        anchors: b_i, the cable anchors on the platform in F_p (m), (m, 3).
        u_p: unit cable directions in F_p, (m, 3).
    """
    a = np.empty((u_p.shape[0], 6))
    a[:, :3] = u_p
    a[:, 3] = anchors[:, 1] * u_p[:, 2] - anchors[:, 2] * u_p[:, 1]
    a[:, 4] = anchors[:, 2] * u_p[:, 0] - anchors[:, 0] * u_p[:, 2]
    a[:, 5] = anchors[:, 0] * u_p[:, 1] - anchors[:, 1] * u_p[:, 0]
    return a


def build_estimate(robot: Cdpr, rtol: float, t: float, pose: Array, distances: Array,
                   usable: Array, waypoint: Waypoint, phase: str,
                   tensions: Array | None = None,
                   cable_lengths: Array | None = None) -> Estimate:
    """The tick's :class:`Estimate`: Â at the camera's pose, and one SVD of it.

    One full SVD ``Â = U Σ Vᵀ`` gives both the truncated pseudo-inverse Â⁺ (singular values
    σ ≤ rtol·σ_max dropped) and ker(Âᵀ), the columns of U beyond the numerical rank.

    Args:
        robot: the nominal model.
        rtol: relative singular-value threshold.
        t: controller clock (s).
        pose: ʷT̂_p (4×4), a rigid transform (built by the controller, not checked here).
        distances, usable, waypoint, phase, tensions, cable_lengths: see :class:`Estimate`.

    Raises:
        ConvergenceError: LAPACK's SVD of Â did not converge.
    """
    _, u_p = robot.cable_directions(pose[:3, :3], pose[:3, 3])
    a = forward_jacobian(robot.anchors, u_p)
    uu, sv, vt, info = _dgesvd(a, full_matrices=1)
    if info != 0:
        raise ConvergenceError(f"the SVD of the forward Jacobian did not converge "
                               f"(LAPACK info={info})")
    rank = int(np.sum(sv > rtol * sv[0]))
    a_pinv = (vt[:rank].T / sv[:rank]) @ uu[:, :rank].T
    desired = spatial.make_pose(waypoint.rotation, waypoint.position)
    return Estimate(t, pose, a, a_pinv, uu[:, rank:], rank, sv, distances, usable, waypoint,
                    desired, phase, tensions, cable_lengths)
