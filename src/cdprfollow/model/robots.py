"""Built-in robots: a registry of presets (name → builder, provenance).

A scenario names its robot by preset (``robot.preset``, docs/scenario.md); the experiment
builds it with :func:`build_robot`. Each :class:`RobotPreset` holds a builder
``build(mass=…, stiffness=…) -> Cdpr`` and a one-line source of its numbers; the robot it
builds carries its own platform box (:attr:`Cdpr.platform_size`), which the simulation
draws. Adding a robot is one call to :func:`register` (or one entry in the built-in list at
the end of this module). A scenario may instead give its robot's whole geometry (exit points,
anchors in a platform frame of its choice, platform box): :func:`custom_robot` builds it,
:func:`to_platform_frame` maps a published table's platform points into F_p (docs/robots.md).

``acrobot`` is the 8-cable suspended CDPR of the paper (ACROBOT, IRT Jules Verne; Rousseau
et al., ICRA 2023, §III-A). Provenance of its numbers (docs/design.md §3):

============================  ==============================================================
exit points                   CASPR model library (published), F_w, m
anchor pattern                CASPR model library: which platform corner and face each cable
                              reaches (an earlier 0.33 × 0.35 × 0.13 m platform)
platform size                 paper: 0.18 × 0.18 × 0.15 m
anchor positions              derived: the CASPR points scaled onto the paper's platform
tension limits 0–80 N         published
mass 2.5 kg                   **chosen** (not published): a light aluminium platform with
                              three ultrasonic sensors and a tag
EA 20 kN                      **chosen** (not published): a few-mm polymer or steel cable;
                              with 0.6–1.2 m cables EA/l = 17–35 kN/m
centre of mass                **chosen**: the centre of the platform box
============================  ==============================================================

CASPR's points at y = 0.354 m lie 4 mm past its 0.35 m platform; the linear map keeps that,
so two anchors sit at |y_p| = 0.092 m instead of 0.090 m.

Statics of the default robot (2.5 kg, 0–80 N): the level pose with the platform bottom at
z = 0.45 m over the cell centre (x, y = 0.6, 0.57 m) is wrench-feasible with a tension margin
of 4.09 N (2.5–4.1 N over x, y in 0.4–0.8 m). Every cable pulls upwards, so the margin is
bounded by the weight, ``s ≤ m g / Σ_i (−u_i · z_w)``: a larger margin needs a heavier
platform (the margin scales with the mass while t_max is not reached), not another crossing
pattern.

``cogiro`` is CoGiRo (LIRMM and Tecnalia), a large 8-cable suspended CDPR: a 15 × 11 m frame
5.4 m high, a 1 m platform of 91 kg, 100–5000 N. Provenance of its numbers (docs/robots.md):

============================  ==============================================================
exit points                   CASPR model library (published): darwinlau/CASPR,
                              data/model_config/models/SCDM/spatial_manipulators/CoGiRo/
                              CoGiRo_cables.xml (link 0 attachments, world frame z up)
platform points               same file (link 1 attachments, in CASPR's platform frame:
                              origin at the bottom-face centre, z up), mapped into F_p by
                              ``diag(1, −1, −1)``
tension limits 100–5000 N     same file (force_min, force_max)
mass 91.058 kg, centre of     CoGiRo_bodies.xml (published): (−0.034, −0.013, 0.264) m in
mass                          CASPR's platform frame, (−0.034, 0.013, −0.264) m in F_p
platform box 1.02 × 0.99 × 1  **chosen** (not published): the anchors' bounding box
EA 1 MN                       **chosen** (not published): a 4 mm steel rope is ≈ 2 MN
============================  ==============================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cdprfollow.errors import ModelError
from cdprfollow.model.cdpr import Cdpr

ACROBOT_EXIT_POINTS = np.array(
    [
        [0.095, 0.040, 1.165],
        [0.045, 0.100, 1.165],
        [0.045, 1.040, 1.165],
        [0.095, 1.095, 1.165],
        [1.035, 1.095, 1.165],
        [1.085, 1.040, 1.165],
        [1.090, 0.095, 1.165],
        [1.035, 0.045, 1.165],
    ]
)
"""Cable exit points of ACROBOT in F_w (m), from the CASPR model library."""

ACROBOT_CASPR_PLATFORM_POINTS = np.array(
    [
        [0.306, 0.000, 0.137],
        [0.000, 0.327, 0.013],
        [0.000, 0.025, 0.137],
        [0.302, 0.354, 0.011],
        [0.013, 0.354, 0.138],
        [0.329, 0.025, 0.012],
        [0.328, 0.332, 0.137],
        [0.028, 0.000, 0.012],
    ]
)
"""Platform points of the CASPR ACROBOT model (m): origin at a platform corner, z up, on a
0.33 × 0.35 × 0.13 m platform; z ≈ 0.137 is the top face, z ≈ 0.012 the bottom face."""

CASPR_PLATFORM_SIZE = (0.33, 0.35, 0.13)
"""Size (x, y, z) of the CASPR ACROBOT platform (m)."""

ACROBOT_PLATFORM_SIZE = (0.18, 0.18, 0.15)
"""Size (x, y, z) of the paper's ACROBOT platform (m)."""


def caspr_to_platform(points: np.ndarray) -> np.ndarray:
    """Map CASPR ACROBOT platform points onto the paper's platform, in F_p.

    F_p has its origin at the bottom-face centre, x_p = x, y_p = −y, z_p down (right-handed,
    ``ʷR_p = diag(1, −1, −1)`` when level). Each point keeps its relative position across the
    platform and its face::

        b = ((x/0.33 − 0.5)·0.18, −(y/0.35 − 0.5)·0.18, −0.15 if on the top face else 0)

    Args:
        points: (m, 3) CASPR platform points (m).

    Returns:
        (m, 3) anchors in F_p (m).
    """
    pts = np.asarray(points, dtype=float)
    sx, sy, sz = CASPR_PLATFORM_SIZE
    px, py, pz = ACROBOT_PLATFORM_SIZE
    top = pts[:, 2] > 0.5 * sz
    return np.column_stack(
        [
            (pts[:, 0] / sx - 0.5) * px,
            -(pts[:, 1] / sy - 0.5) * py,
            np.where(top, -pz, 0.0),
        ]
    )


def acrobot(mass: float = 2.5, stiffness: float = 20000.0) -> Cdpr:
    """The ACROBOT 8-cable suspended CDPR (paper §III-A, geometry from CASPR).

    Exit points as published in the CASPR model library; anchors on the paper's
    0.18 × 0.18 × 0.15 m platform with CASPR's crossing pattern (cables 1, 3, 5, 7 to the top
    face, 2, 4, 6, 8 to the bottom face), see :func:`caspr_to_platform`. Tension limits
    0–80 N (published). The mass and the cable stiffness are **not published** and are chosen.

    Args:
        mass: platform mass (kg); chosen default 2.5 kg.
        stiffness: axial stiffness EA of every cable (N); chosen default 20 kN.

    Returns:
        The robot model; its centre of mass is the centre of the platform box,
        (0, 0, −0.075) m in F_p, and its ``platform_size`` that box.
    """
    return Cdpr(
        exit_points=ACROBOT_EXIT_POINTS,
        anchors=caspr_to_platform(ACROBOT_CASPR_PLATFORM_POINTS),
        mass=mass,
        center_of_mass=np.array([0.0, 0.0, -0.5 * ACROBOT_PLATFORM_SIZE[2]]),
        stiffness=np.full(len(ACROBOT_EXIT_POINTS), stiffness),
        tension_min=0.0,
        tension_max=80.0,
        platform_size=ACROBOT_PLATFORM_SIZE,
    )


COGIRO_EXIT_POINTS = np.array(
    [
        [-7.1775, -5.4361, 5.3911],
        [-7.4594, -5.1504, 5.3999],
        [-7.3911, 5.1940, 5.3976],
        [-7.1026, 5.4753, 5.4094],
        [7.2398, 5.3759, 5.4093],
        [7.5208, 5.0851, 5.4200],
        [7.4461, -5.2539, 5.3874],
        [7.1608, -5.5342, 5.3973],
    ]
)
"""Cable exit points of CoGiRo in F_w (m), as published in CASPR's CoGiRo_cables.xml."""

COGIRO_CASPR_PLATFORM_POINTS = np.array(
    [
        [0.5032, -0.4928, 0.0],
        [-0.5097, 0.3508, 0.9976],
        [-0.5032, -0.2700, 0.0],
        [0.4960, 0.3561, 0.9996],
        [-0.5032, 0.4928, 0.0],
        [0.4998, -0.3404, 0.9991],
        [0.5021, 0.2750, -0.0007],
        [-0.5045, -0.3463, 0.9976],
    ]
)
"""Platform points of CoGiRo (m) as published in CASPR's CoGiRo_cables.xml: origin at the
bottom-face centre, z up, x and y as the world's when level."""

CASPR_BOTTOM_Z_UP_AXES = np.diag([1.0, -1.0, -1.0])
"""Axes (rows, in F_p) of CASPR's bottom-origin z-up platform frame: see
:func:`to_platform_frame`."""

COGIRO_PLATFORM_SIZE = (1.02, 0.99, 1.0)
"""Platform box of CoGiRo (m), **chosen**: the bounding box of its anchors."""

COGIRO_MASS = 91.058
"""Platform mass of CoGiRo (kg), as published in CASPR's CoGiRo_bodies.xml."""

COGIRO_CENTER_OF_MASS = np.array([-0.034, 0.013, -0.264])
"""Centre of mass of CoGiRo in F_p (m): CASPR's (−0.034, −0.013, 0.264) m mapped by
``diag(1, −1, −1)``."""


def cogiro(mass: float = COGIRO_MASS, stiffness: float = 1.0e6) -> Cdpr:
    """CoGiRo, the large 8-cable suspended CDPR of LIRMM and Tecnalia (CASPR model library).

    Exit points, platform points, tension limits (100–5000 N), mass and centre of mass as
    published in CASPR's CoGiRo model; the platform box (the anchors' bounding box) and the
    cable stiffness are **not published** and are chosen.

    Args:
        mass: platform mass (kg); default the published 91.058 kg.
        stiffness: axial stiffness EA of every cable (N); chosen default 1 MN.

    Returns:
        The robot model, with ``platform_size`` 1.02 × 0.99 × 1.0 m.
    """
    return Cdpr(
        exit_points=COGIRO_EXIT_POINTS,
        anchors=to_platform_frame(COGIRO_CASPR_PLATFORM_POINTS, np.zeros(3),
                                  CASPR_BOTTOM_Z_UP_AXES),
        mass=mass,
        center_of_mass=COGIRO_CENTER_OF_MASS.copy(),
        stiffness=np.full(len(COGIRO_EXIT_POINTS), stiffness),
        tension_min=100.0,
        tension_max=5000.0,
        platform_size=COGIRO_PLATFORM_SIZE,
    )


# ------------------------------------------------------------------- your own robot


def to_platform_frame(points: np.ndarray, offset: np.ndarray | None = None,
                      axes: np.ndarray | None = None) -> np.ndarray:
    """Points given in a platform frame of the user's choice, expressed in F_p.

    Published tables often use a centre-origin, z-up platform frame, while F_p has its
    origin at the bottom-face centre and z_p down (docs/robots.md). The user's frame F_u is
    stated by its origin in F_p (``offset``) and its axes in F_p (the rows of ``axes``), so
    a point of coordinates ``c`` in F_u is, in F_p::

        b = offset + axesᵀ c        (row k of axes: the k-th axis of F_u, in F_p)

    Args:
        points: (m, 3) points in F_u (m).
        offset: (3,) origin of F_u in F_p (m); default the origin of F_p.
        axes: (3, 3) rows: the axes of F_u in F_p, orthonormal and right-handed; default
            the identity (F_u is F_p).

    Returns:
        (m, 3) points in F_p (m); ``points`` itself when F_u is F_p.

    Raises:
        ModelError: ``axes`` is not a rotation (orthonormal rows, determinant +1).
    """
    pts = np.asarray(points, dtype=float)
    if offset is None and axes is None:
        return pts
    o = np.zeros(3) if offset is None else np.asarray(offset, dtype=float).reshape(3)
    r = np.eye(3) if axes is None else np.asarray(axes, dtype=float).reshape(3, 3)
    check_frame_axes(r)
    return o + pts @ r


def check_frame_axes(axes: np.ndarray, tol: float = 1e-6) -> None:
    """Refuse frame axes that are not a rotation (rows orthonormal within ``tol``, det +1).

    Raises:
        ModelError: naming what is wrong (not orthonormal, or left-handed).
    """
    r = np.asarray(axes, dtype=float)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        raise ModelError(f"frame axes: expected a 3×3 array of numbers, got shape {r.shape}")
    if np.abs(r @ r.T - np.eye(3)).max() > tol:
        raise ModelError("frame axes: the rows must be orthonormal (unit axes at right "
                         "angles), got " + str(np.round(r, 6).tolist()))
    if np.linalg.det(r) < 0.0:
        raise ModelError("frame axes: a left-handed frame; flip one axis (F_p is "
                         "right-handed)")


def custom_robot(exit_points: np.ndarray, anchors: np.ndarray, *, mass: float,
                 center_of_mass: np.ndarray, stiffness: float | np.ndarray,
                 tension_min: float, tension_max: float,
                 platform_size: tuple[float, float, float] | None,
                 anchor_frame_offset: np.ndarray | None = None,
                 anchor_frame_axes: np.ndarray | None = None) -> Cdpr:
    """A robot from its published geometry (a scenario's ``[robot]`` without ``preset``).

    Args:
        exit_points: (m, 3) cable exit points in F_w (m); two cables may share one.
        anchors: (m, 3) anchors in the user's platform frame (m), see
            :func:`to_platform_frame`.
        mass: platform mass (kg).
        center_of_mass: (3,) centre of mass in F_p (m).
        stiffness: EA of every cable, or one per cable (N).
        tension_min: lowest admissible tension (N).
        tension_max: highest admissible tension (N).
        platform_size: the platform box along x_p, y_p, z_p (m), or None.
        anchor_frame_offset: origin of the anchors' frame in F_p (m).
        anchor_frame_axes: the anchors' frame axes in F_p (rows).

    Returns:
        The robot model.

    Raises:
        ModelError: a value the model refuses (counts, coincident anchors, …).
    """
    return Cdpr(
        exit_points=np.asarray(exit_points, dtype=float),
        anchors=to_platform_frame(anchors, anchor_frame_offset, anchor_frame_axes),
        mass=mass, center_of_mass=np.asarray(center_of_mass, dtype=float),
        stiffness=np.asarray(stiffness, dtype=float),  # a scalar is broadcast by Cdpr
        tension_min=tension_min, tension_max=tension_max, platform_size=platform_size,
    )


def describe(robot: Cdpr) -> str:
    """One line of a robot's size: cables, frame extent (the exit points' bounding box,
    m) and platform box (m)."""
    lo, hi = robot.exit_points.min(axis=0), robot.exit_points.max(axis=0)
    z = f"{lo[2]:.4g} m" if hi[2] - lo[2] < 5e-4 else f"{lo[2]:.4g}–{hi[2]:.4g} m"
    box = ("unknown" if robot.platform_size is None
           else " × ".join(f"{v:.3g}" for v in robot.platform_size) + " m")
    return (f"{robot.n_cables} cables, frame {hi[0] - lo[0]:.3g} × {hi[1] - lo[1]:.3g} m "
            f"(exit points at z = {z}), platform {box}, "
            f"{robot.tension_min:g}–{robot.tension_max:g} N")


# ---------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class RobotPreset:
    """A named robot.

    Attributes:
        name: the preset's name, as in ``robot.preset`` of a scenario.
        build: ``build(mass=…, stiffness=…) -> Cdpr``: the robot with that platform mass
            (kg) and cable EA (N), every other number its own (including
            ``platform_size``, the box the simulation draws).
        source: where its numbers come from, one line (the module docstring of the builder
            gives the details).
    """

    name: str
    build: Callable[..., Cdpr]
    source: str


_PRESETS: dict[str, RobotPreset] = {}


def register(preset: RobotPreset, *, replace: bool = False) -> RobotPreset:
    """Add a robot preset to the registry.

    Args:
        preset: the preset; its ``name`` becomes a valid ``robot.preset``.
        replace: allow replacing a preset of the same name.

    Returns:
        ``preset``.

    Raises:
        ModelError: the name is empty or already taken (without ``replace``).
    """
    if not isinstance(preset, RobotPreset) or not preset.name or not callable(preset.build):
        raise ModelError(f"robots.register: expected a RobotPreset with a name and a builder, "
                         f"got {preset!r}")
    if preset.name in _PRESETS and not replace:
        raise ModelError(f"robots.register: a preset named {preset.name!r} exists; pick another "
                         "name or pass replace=True")
    _PRESETS[preset.name] = preset
    return preset


def unregister(name: str) -> None:
    """Remove a preset (no error if it is not registered)."""
    _PRESETS.pop(name, None)


def preset_names() -> tuple[str, ...]:
    """Names of the registered presets, in registration order."""
    return tuple(_PRESETS)


def get_preset(name: str) -> RobotPreset:
    """The preset of that name.

    Raises:
        ModelError: unknown name (the message lists the known ones).
    """
    try:
        return _PRESETS[name]
    except (KeyError, TypeError):
        known = ", ".join(repr(n) for n in _PRESETS)
        raise ModelError(f"unknown robot preset {name!r}; known presets: {known}") from None


def build_robot(name: str, mass: float, stiffness: float) -> Cdpr:
    """The robot of preset ``name`` with that platform mass (kg) and cable EA (N)."""
    return get_preset(name).build(mass=mass, stiffness=stiffness)


register(RobotPreset(
    name="acrobot", build=acrobot,
    source="ACROBOT (IRT Jules Verne; paper §III-A): CASPR exit points and crossing pattern, "
           "the paper's 0.18 × 0.18 × 0.15 m platform, 0–80 N (docs/design.md §3)",
))
register(RobotPreset(
    name="cogiro", build=cogiro,
    source="CoGiRo (LIRMM and Tecnalia): exit points, platform points, 100–5000 N, mass "
           "91.058 kg from CASPR's model library (darwinlau/CASPR, SCDM/spatial_manipulators/"
           "CoGiRo); box and EA chosen (docs/robots.md)",
))
