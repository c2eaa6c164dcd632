"""The fusion laws of the controller, listed once: name → law (``ControllerConfig.law``).

Each :class:`FusionLaw` maps the tick's two task values — T1 (distances) and T2 (camera), as
:class:`~cdprfollow.control.tasks.TaskValue` — and the tick's
:class:`~cdprfollow.control.estimate.Estimate` to cable velocities (m/s), with one signature
``velocity(context, estimate, primary, secondary)``. :data:`LAWS` is the registry the
controller dispatches through; the scenario's ``task.law``, ``cdpr-follow compare --laws``
and the documentation read their names from it (:data:`LAW_NAMES`).

* ``gpm`` — the paper's law, eq. (24) (:func:`~cdprfollow.control.laws.gpm_velocity`);
* ``gpm-classic`` — the classic gradient projection
  (:func:`~cdprfollow.control.laws.classic_gpm_velocity`);
* ``pbvs`` — the camera alone (:func:`~cdprfollow.control.baselines.pbvs_velocity`);
* ``ivw`` — feature-level inverse-variance weighting, eq. (10)–(11)
  (:func:`~cdprfollow.control.baselines.ivw_velocity`);
* ``gpm-full`` — eq. (24) with the full distance interaction matrix of the running beam model,
  whatever ``ControllerConfig.interaction`` says;
* ``gpm-preview`` — eq. (24) on the constant eq. (4), its T1 regulated so that the readings
  decay as eq. (23) says through the interaction matrix of a local surface model in the
  encoder frame (the normals and nearest echoes under the beams), and Â built at the
  encoders' pose (:mod:`~cdprfollow.control.preview`); the controller computes that
  regulated error (``laws.regulated_error_for``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from cdprfollow.control import baselines, laws
from cdprfollow.control.estimate import Estimate
from cdprfollow.control.tasks import TaskValue
from cdprfollow.errors import ModelError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LawContext:
    """What a law needs besides the tick's tasks: gains and constants of the controller.

    Attributes:
        lambda1: λ1 (1/s), eq. (23).
        gain_ratio: r_λ = λ2/λ1.
        lambda2: λ2 = r_λ λ1 (1/s).
        rtol: relative singular-value threshold of every pseudo-inverse.
        sensor_positions: O_pS_i (m), (n, 3), nominal (``ivw``).
        ivw_weights: ``(w_d, w_v)`` of the shared DoF (z, θx, θy) (``ivw``, eq. 10).
    """

    lambda1: float
    gain_ratio: float
    lambda2: float
    rtol: float
    sensor_positions: Array
    ivw_weights: tuple[Array, Array]


LawFunction = Callable[[LawContext, Estimate, TaskValue, TaskValue], Array]
"""``velocity(context, estimate, primary, secondary) -> l̇`` (m/s), shape (m,)."""


@dataclass(frozen=True)
class FusionLaw:
    """One fusion law of the registry.

    Attributes:
        name: the name ``ControllerConfig.law`` takes.
        summary: one line for the documentation and the CLI.
        velocity: the law, :data:`LawFunction`.
        interaction: ``"full"`` forces T1's full interaction matrix; None: the configuration's.
        uses_distances: whether the law regulates the distance (the path's start then waits
            for the platform to settle at s*).
        prioritised: T1 has strict priority (J1 l̇ = −λ1 e1 whatever e2, and T2 acts in
            ker J1): the gradient projection laws.
        preview: the controller adds the preview feed-forward ė1* to T1
            (:class:`~cdprfollow.control.preview.PreviewModel`): J1 l̇ = −λ1 e1 + ė1*.
    """

    name: str
    summary: str
    velocity: LawFunction
    interaction: Literal["constant", "full"] | None = None
    uses_distances: bool = True
    prioritised: bool = True
    preview: bool = False


def _gpm(ctx: LawContext, est: Estimate, t1: TaskValue, t2: TaskValue) -> Array:
    return laws.gpm_velocity(t1.jacobian, t1.regulated, t2.jacobian, t2.regulated, ctx.lambda1,
                             ctx.gain_ratio, rtol=ctx.rtol)


def _classic(ctx: LawContext, est: Estimate, t1: TaskValue, t2: TaskValue) -> Array:
    return laws.classic_gpm_velocity(t1.jacobian, t1.regulated, t2.jacobian, t2.regulated,
                                     ctx.lambda1, ctx.lambda2, rtol=ctx.rtol)


def _pbvs(ctx: LawContext, est: Estimate, t1: TaskValue, t2: TaskValue) -> Array:
    return baselines.pbvs_velocity(t2.jacobian, t2.regulated, ctx.lambda2, rtol=ctx.rtol)


def _ivw(ctx: LawContext, est: Estimate, t1: TaskValue, t2: TaskValue) -> Array:
    w_d, w_v = ctx.ivw_weights
    return baselines.ivw_velocity(est.a_pinv, t1.regulated, t2.regulated, est.pose[:3, :3],
                                  ctx.sensor_positions, ctx.lambda1, ctx.lambda2, w_d, w_v,
                                  rtol=ctx.rtol)


LAWS: Mapping[str, FusionLaw] = MappingProxyType({law.name: law for law in (
    FusionLaw("gpm", "eq. (24), the paper's gradient projection", _gpm),
    FusionLaw("gpm-classic", "classic gradient projection, l̇ = −λ1 J1⁺ e1 − λ2 P1 J2⁺ e2",
              _classic),
    FusionLaw("pbvs", "the camera alone, l̇ = −λ2 J2⁺ e2", _pbvs, uses_distances=False,
              prioritised=False),
    FusionLaw("ivw", "feature-level inverse-variance weighting of z, roll, pitch (eq. 10–11)",
              _ivw, prioritised=False),
    FusionLaw("gpm-full", "eq. (24) with the full distance interaction matrix of the running "
              "beam model", _gpm, interaction="full"),
    FusionLaw("gpm-preview", "eq. (24) driven through the interaction matrix of the surface "
              "the sensors have read, Â at the encoders' pose", _gpm, interaction="constant",
              preview=True),
)})
"""The registry: every fusion law the controller accepts, by name, in documentation order."""

LAW_NAMES: tuple[str, ...] = tuple(LAWS)
"""The names of :data:`LAWS`, in order."""


def get_law(name: str) -> FusionLaw:
    """The law of that name.

    Raises:
        ModelError: no such law (the message lists the known ones).
    """
    law = LAWS.get(name) if isinstance(name, str) else None
    if law is None:
        raise ModelError(f"ControllerConfig.law: expected one of "
                         f"{', '.join(repr(x) for x in LAW_NAMES)}, got {name!r}")
    return law
