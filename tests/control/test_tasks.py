"""Tasks T1 (distance sensors) and T2 (camera PBVS): errors and interaction matrices.

Every interaction matrix is checked against central finite differences of the quantity it
differentiates, moving the platform with ``spatial.integrate_twist`` (a body twist in F_p).

Finite-difference tolerance: with step h the central difference has truncation error
≈ h²/6·|f'''| and round-off error ≈ eps·|f|/h. Lengths here are ≲ 1 m, angles ≲ π, and their
third derivatives along a unit twist are O(1) (lever arms ≲ 1 m), so
``FD_TOL = 10 (eps/h + h²)`` bounds both with a margin of 10.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdprfollow.model import spatial as sp
from cdprfollow.errors import ModelError
from cdprfollow.control.tasks import DistanceTask, PoseTask, distance_interaction_matrix, estimate_plane

H = 1e-6
EPS = np.finfo(float).eps
FD_TOL = 10.0 * (EPS / H + H**2)
R_UPRIGHT = np.diag([1.0, -1.0, -1.0])           # ʷR_p of the nominal pose, z_p down

# A plausible triangle of three sensors under a 0.18 m platform (F_p, m).
SENSORS = np.array([[0.06, 0.0, 0.0], [-0.03, 0.052, 0.0], [-0.03, -0.052, 0.0]])


def random_rotation(rng: np.random.Generator, scale: float = np.pi) -> np.ndarray:
    return sp.so3_exp(rng.normal(size=3) / np.sqrt(3.0) * scale)


def plane_setup(rng: np.random.Generator, tilt: float = 0.3):
    """A platform pose and a plane below it, the plane's normal pointing into the surface."""
    rotation = R_UPRIGHT @ random_rotation(rng, 0.2)
    pose = sp.make_pose(rotation, [0.6, 0.5, 0.6] + rng.uniform(-0.1, 0.1, 3))
    # A normal within `tilt` rad of −z_w (downwards: from the sensors into the surface).
    normal_w = sp.rotation_about(rng.normal(size=3), tilt) @ np.array([0.0, 0.0, -1.0])
    point_w = np.array([0.5, 0.6, 0.35])
    return pose, point_w, normal_w


def sensor_distances(pose, positions, axis, point_w, normal_w, beam):
    """Distances of the sensor model: along the beam ('ray') or along the normal ('normal')."""
    r, t = pose[:3, :3], pose[:3, 3]
    origins = positions @ r.T + t
    gap = (point_w - origins) @ normal_w
    if beam == "normal":
        return gap
    return gap / (normal_w @ (r @ axis))


def fd_jacobian(fun, pose, h=H):
    cols = []
    for k in range(6):
        e = np.zeros(6)
        e[k] = 1.0
        cols.append((fun(sp.integrate_twist(pose, e, h)) - fun(sp.integrate_twist(pose, e, -h)))
                    / (2 * h))
    return np.column_stack(cols)


def printed_eq2(positions, normals, distances, axis):
    """Eq. (2) as printed: the rotation term with the wrong sign. Must FAIL the FD check."""
    lever = distances[:, None] * axis + positions
    return -np.hstack((normals, -np.cross(lever, normals))) / (normals @ axis)[:, None]


# -- DistanceTask: the constant model (eq. 4) ---------------------------------------------------


def test_constant_model_is_eq4() -> None:
    task = DistanceTask(SENSORS)
    x, y = SENSORS[:, 0], SENSORS[:, 1]
    expected = np.column_stack((np.zeros(3), np.zeros(3), -np.ones(3), -y, x, np.zeros(3)))
    np.testing.assert_array_equal(task.interaction_matrix(), expected)
    assert task.interaction_matrix().flags.writeable       # a copy the caller may modify


@pytest.mark.parametrize("beam", ["ray", "normal"])
def test_constant_model_matches_fd_on_parallel_plane_with_sensors_off_z0(beam: str) -> None:
    """At n_T = n_S the sensor heights do not enter: eq. (4) holds for any z_i."""
    positions = SENSORS + np.array([[0.0, 0.0, 0.01], [0.0, 0.0, -0.02], [0.0, 0.0, 0.03]])
    task = DistanceTask(positions, beam=beam)
    pose = sp.make_pose(R_UPRIGHT, [0.6, 0.6, 0.55])
    point_w, normal_w = np.array([0.0, 0.0, 0.35]), np.array([0.0, 0.0, -1.0])
    fd = fd_jacobian(lambda t: sensor_distances(t, positions, task.sensor_axis, point_w,
                                                normal_w, beam), pose)
    np.testing.assert_allclose(task.interaction_matrix(), fd, atol=FD_TOL)
    # Same rows as sensors on z = 0.
    np.testing.assert_array_equal(task.interaction_matrix(),
                                  DistanceTask(SENSORS).interaction_matrix())


def test_moving_down_shortens_the_distance() -> None:
    """s is measured along +z_p (down): v_z > 0 decreases s, ṡ = −v_z (eq. 4, column 3)."""
    task = DistanceTask(SENSORS)
    pose = sp.make_pose(R_UPRIGHT, [0.6, 0.6, 0.55])
    floor = (np.zeros(3), np.array([0.0, 0.0, -1.0]))
    s0 = sensor_distances(pose, SENSORS, task.sensor_axis, *floor, "ray")
    moved = sp.integrate_twist(pose, [0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 0.01)
    s1 = sensor_distances(moved, SENSORS, task.sensor_axis, *floor, "ray")
    np.testing.assert_allclose(s1 - s0, -0.01, atol=1e-15)
    np.testing.assert_array_equal(task.interaction_matrix()[:, 2], -1.0)


def test_general_sensor_axis_constant_rows() -> None:
    axis = np.array([0.1, -0.2, 1.0])
    task = DistanceTask(SENSORS, sensor_axis=axis)
    n_s = axis / np.linalg.norm(axis)
    pose = sp.make_pose(R_UPRIGHT, [0.6, 0.6, 0.55])
    # A plane normal to the beam: n_T = n_S.
    normal_w = R_UPRIGHT @ n_s
    fd = fd_jacobian(lambda t: sensor_distances(t, SENSORS, n_s, np.zeros(3), normal_w, "ray"),
                     pose)
    np.testing.assert_allclose(task.interaction_matrix(), fd, atol=FD_TOL)


# -- DistanceTask: the full, sign-corrected eq. (2) ---------------------------------------------


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("beam", ["ray", "normal"])
def test_full_model_matches_fd_on_tilted_plane(seed: int, beam: str) -> None:
    rng = np.random.default_rng(seed)
    positions = SENSORS + rng.normal(size=(3, 3)) * [0.01, 0.01, 0.005]
    task = DistanceTask(positions, model="full", beam=beam)
    pose, point_w, normal_w = plane_setup(rng)
    dist = lambda t: sensor_distances(t, positions, task.sensor_axis, point_w, normal_w, beam)
    s = dist(pose)
    normals = np.tile(pose[:3, :3].T @ normal_w, (3, 1))
    fd = fd_jacobian(dist, pose)
    np.testing.assert_allclose(task.interaction_matrix(s, normals), fd, atol=FD_TOL)
    # Without normals the task estimates the (common) plane normal from the distances.
    np.testing.assert_allclose(task.interaction_matrix(s), fd, atol=FD_TOL)


def test_printed_eq2_sign_fails_the_fd_check() -> None:
    """Guard against 'fixing' the sign back: the printed eq. (2) disagrees with the truth."""
    rng = np.random.default_rng(7)
    task = DistanceTask(SENSORS, model="full")
    pose, point_w, normal_w = plane_setup(rng)
    dist = lambda t: sensor_distances(t, SENSORS, task.sensor_axis, point_w, normal_w, "ray")
    s = dist(pose)
    normals = np.tile(pose[:3, :3].T @ normal_w, (3, 1))
    fd = fd_jacobian(dist, pose)
    wrong = printed_eq2(SENSORS, normals, s, task.sensor_axis)
    # The rotation columns are off by twice the lever arm: ~0.1 m, 10⁸ × FD_TOL.
    assert np.abs(wrong[:, 3:] - fd[:, 3:]).max() > 0.05
    np.testing.assert_allclose(wrong[:, :3], fd[:, :3], atol=FD_TOL)
    # Also at n_T = n_S, where the printed form gives +y_i, −x_i instead of eq. (4).
    n_s = np.tile(task.sensor_axis, (3, 1))
    wrong_eq4 = printed_eq2(SENSORS, n_s, np.full(3, 0.2), task.sensor_axis)
    np.testing.assert_array_equal(wrong_eq4[:, 3:5], -DistanceTask(SENSORS)
                                  .interaction_matrix()[:, 3:5])


@pytest.mark.parametrize("beam", ["ray", "normal"])
def test_full_model_reduces_to_eq4_when_normals_equal_the_axis(beam: str) -> None:
    full = DistanceTask(SENSORS, model="full", beam=beam)
    constant = DistanceTask(SENSORS)
    s = np.array([0.21, 0.19, 0.2])
    np.testing.assert_allclose(full.interaction_matrix(s, full.sensor_axis),
                               constant.interaction_matrix(), atol=1e-16)


def test_ray_and_normal_models_differ_on_a_tilted_plane() -> None:
    """The two beams are different sensors: each matrix is the Jacobian of its own model."""
    n = sp.rotation_about([1.0, 0.0, 0.0], 0.3) @ np.array([0.0, 0.0, 1.0])
    s = np.array([0.2, 0.22, 0.18])
    ray = distance_interaction_matrix(SENSORS, n, s, beam="ray")
    normal = distance_interaction_matrix(SENSORS, n, s, beam="normal")
    assert np.abs(ray - normal).max() > 0.01


def test_full_model_input_checks() -> None:
    task = DistanceTask(SENSORS, model="full")
    s = np.full(3, 0.2)
    with pytest.raises(ModelError, match="n·n_S"):
        task.interaction_matrix(s, [0.0, 0.0, -1.0])              # outward normal
    with pytest.raises(ModelError, match="distances"):
        task.interaction_matrix(None, [0.0, 0.0, 1.0])            # ray needs the lever
    with pytest.raises(ModelError, match="distances or normals"):
        task.interaction_matrix()
    with pytest.raises(ModelError, match="finite"):
        task.interaction_matrix([0.2, np.nan, 0.2])
    with pytest.raises(ModelError, match="shape"):
        task.interaction_matrix(s, np.ones((2, 3)))
    # beam="normal" does not need distances when the normals are given.
    DistanceTask(SENSORS, model="full", beam="normal").interaction_matrix(None, [0, 0, 1.0])


# -- DistanceTask: error, jacobian, validation --------------------------------------------------


def test_error_and_jacobian() -> None:
    task = DistanceTask(SENSORS, desired_distance=0.2)
    np.testing.assert_allclose(task.error([0.25, 0.2, 0.15]), [0.05, 0.0, -0.05], atol=1e-17)
    a_pinv = np.random.default_rng(0).normal(size=(6, 8))
    np.testing.assert_allclose(task.jacobian(a_pinv), task.interaction_matrix() @ a_pinv)
    with pytest.raises(ModelError, match=r"\(6, m\)"):
        task.jacobian(a_pinv.T)
    with pytest.raises(ModelError, match="sensors \\[1\\]"):
        task.error([0.2, np.inf, 0.2])
    with pytest.raises(ModelError, match="shape"):
        task.error([0.2, 0.2])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sensor_positions": SENSORS[:2]}, "n >= 3"),
        ({"sensor_positions": [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]}, "collinear"),
        ({"sensor_positions": SENSORS, "desired_distance": -0.2}, "desired_distance"),
        ({"sensor_positions": SENSORS, "model": "exact"}, "model"),
        ({"sensor_positions": SENSORS, "beam": "cone"}, "beam"),
        ({"sensor_positions": SENSORS, "sensor_axis": (0, 0, 0)}, "non-zero"),
    ],
)
def test_distance_task_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        DistanceTask(**kwargs)


# -- estimate_plane -----------------------------------------------------------------------------


@pytest.mark.parametrize("n_sensors", [3, 5])
@pytest.mark.parametrize("beam", ["ray", "normal"])
def test_estimate_plane_recovers_a_known_plane(n_sensors: int, beam: str) -> None:
    rng = np.random.default_rng(n_sensors)
    positions = np.column_stack((rng.uniform(-0.08, 0.08, (n_sensors, 2)), np.zeros(n_sensors)))
    axis = np.array([0.0, 0.0, 1.0])
    normal = sp.rotation_about([0.3, 1.0, 0.0], 0.4) @ axis
    offset = 0.21
    gap = offset - positions @ normal                      # perpendicular distances
    distances = gap if beam == "normal" else gap / (normal @ axis)
    n_est, d_est = estimate_plane(positions, distances, axis, beam=beam)
    np.testing.assert_allclose(n_est, normal, atol=1e-12)
    assert abs(d_est - offset) < 1e-12


def test_estimate_plane_orients_the_normal_and_ignores_missing_readings() -> None:
    positions = np.vstack((SENSORS, [[0.0, 0.0, 0.0]]))
    n_est, d_est = estimate_plane(positions, [0.2, 0.2, 0.2, np.nan])
    np.testing.assert_allclose(n_est, [0.0, 0.0, 1.0], atol=1e-15)
    assert abs(d_est - 0.2) < 1e-15


def test_estimate_plane_errors() -> None:
    with pytest.raises(ModelError, match="3 finite"):
        estimate_plane(SENSORS, [0.2, np.nan, 0.2])
    with pytest.raises(ModelError, match="collinear"):
        estimate_plane([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], [0.2, 0.2, 0.2])
    with pytest.raises(ModelError, match="shape"):
        estimate_plane(SENSORS, [0.2, 0.2])
    with pytest.raises(ModelError, match="exceed"):
        estimate_plane(SENSORS, [0.0, 0.5, 0.0], beam="normal")
    off_plane = SENSORS + np.array([[0, 0, 0.0], [0, 0, 0.02], [0, 0, 0]])
    with pytest.raises(ModelError, match="coplanar"):
        estimate_plane(np.vstack((off_plane, [[0.0, 0.0, -0.01]])), np.full(4, 0.2),
                       beam="normal")


# -- PoseTask -----------------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 1e-4, 0.3, 1.0, 2.0, 2.5])
@pytest.mark.parametrize("seed", range(3))
def test_pose_interaction_matrix_matches_fd(angle: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    desired = sp.make_pose(R_UPRIGHT @ random_rotation(rng, 0.3), rng.uniform(0.3, 0.9, 3))
    error_rotation = sp.rotation_about(rng.normal(size=3), angle)
    pose = sp.make_pose(desired[:3, :3] @ error_rotation, rng.uniform(0.3, 0.9, 3))
    task = PoseTask()
    np.testing.assert_allclose(np.linalg.norm(task.error(pose, desired)[3:]), angle, atol=1e-12)
    fd = fd_jacobian(lambda t: task.error(t, desired), pose)
    np.testing.assert_allclose(task.interaction_matrix(pose, desired), fd, atol=FD_TOL)


def test_pose_error_definition() -> None:
    rng = np.random.default_rng(11)
    desired = sp.make_pose(R_UPRIGHT, [0.5, 0.5, 0.5])
    pose = sp.make_pose(R_UPRIGHT @ sp.rotation_about([0, 0, 1], 0.2), [0.6, 0.4, 0.5])
    e = PoseTask().error(pose, desired)
    np.testing.assert_allclose(e[:3], [0.1, -0.1, 0.0], atol=1e-15)
    # θu of ᵖ*R_p = (ʷR_p*)ᵀ ʷR_p: a yaw of +0.2 rad about z_p.
    np.testing.assert_allclose(e[3:], [0.0, 0.0, 0.2], atol=1e-15)
    a_pinv = rng.normal(size=(6, 8))
    np.testing.assert_allclose(PoseTask().jacobian(a_pinv, pose, desired),
                               PoseTask().interaction_matrix(pose, desired) @ a_pinv)


def test_naive_eq7_to_9_flips_the_yaw_feedback() -> None:
    """blockdiag(ʷR_p, ʷR_p) (eq. 7–9 with L_ω = I) has the wrong sign on yaw for z_p down."""
    desired = sp.make_pose(R_UPRIGHT, [0.5, 0.5, 0.5])
    pose = sp.make_pose(R_UPRIGHT @ sp.rotation_about([0, 0, 1], 0.35), [0.5, 0.5, 0.5])
    task = PoseTask()
    fd = fd_jacobian(lambda t: task.error(t, desired), pose)
    naive = np.zeros((6, 6))
    naive[:3, :3] = naive[3:, 3:] = pose[:3, :3]
    assert fd[5, 5] > 0.9 and naive[5, 5] < -0.9
    assert np.abs(naive - fd).max() > 1.0


@pytest.mark.parametrize("interaction", ["correct", "naive"])
def test_closed_loop_from_20_deg_yaw(interaction: str) -> None:
    """PBVS v = −λ L2⁻¹ e2 from a 20° yaw error: converges with ᵖL2, diverges with naive.

    With the exact L2 the loop is ė = −λ e; forward Euler with λ dt = 0.01 decays as
    (1 − λdt)^N ≤ e^{−λT}, so after T = 5 s the whole error is at most e^{−5} of its start.
    """
    lam, dt, steps = 1.0, 0.01, 500
    desired = sp.make_pose(R_UPRIGHT, [0.5, 0.5, 0.5])
    pose = sp.make_pose(R_UPRIGHT @ sp.rotation_about([0, 0, 1], np.radians(20)),
                        [0.55, 0.45, 0.5])
    task = PoseTask()
    yaw0 = np.radians(20)
    e0 = np.linalg.norm(task.error(pose, desired))
    for _ in range(steps):
        e = task.error(pose, desired)
        if interaction == "correct":
            l2 = task.interaction_matrix(pose, desired)
        else:
            l2 = np.zeros((6, 6))
            l2[:3, :3] = l2[3:, 3:] = pose[:3, :3]
        pose = sp.integrate_twist(pose, -lam * np.linalg.solve(l2, e), dt)
    yaw = np.linalg.norm(task.error(pose, desired)[3:])
    if interaction == "correct":
        # (1 − λdt)^N = e^{−5.025}: a 2.5 % margin under e^{−5} for the O(dt²) terms.
        assert np.linalg.norm(task.error(pose, desired)) <= e0 * np.exp(-lam * dt * steps)
    else:
        assert yaw > 5 * yaw0


@given(st.floats(0.0, 2.5), st.integers(0, 2**32 - 1))
@settings(max_examples=40, deadline=None, derandomize=True)
def test_pose_error_is_zero_at_the_desired_pose_and_odd(angle: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    desired = sp.make_pose(random_rotation(rng), rng.uniform(-1, 1, 3))
    task = PoseTask()
    np.testing.assert_allclose(task.error(desired, desired), 0.0, atol=1e-15)
    axis = rng.normal(size=3)
    plus = sp.make_pose(desired[:3, :3] @ sp.rotation_about(axis, angle), desired[:3, 3])
    minus = sp.make_pose(desired[:3, :3] @ sp.rotation_about(axis, -angle), desired[:3, 3])
    np.testing.assert_allclose(task.error(plus, desired), -task.error(minus, desired),
                               atol=1e-12)


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        (np.eye(3), "4×4"),
        (np.diag([1.0, 1.0, 2.0, 1.0]), "rotation"),
        (np.vstack((np.eye(4)[:3], [1.0, 0, 0, 1])), "last row"),
        (np.full((4, 4), np.nan), "finite"),
    ],
)
def test_pose_task_validation(pose: np.ndarray, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        PoseTask().error(pose, np.eye(4))


# -- the task protocol: compute(estimate) ---------------------------------------------------------

from cdprfollow.control.estimate import Estimate  # noqa: E402
from cdprfollow.control.tasks import CentroidDistanceTask, TaskValue  # noqa: E402
from cdprfollow.control.trajectory import Waypoint  # noqa: E402


def identity_estimate(pose, distances, desired, *, usable=None, phase="hold",
                      velocity=(0.0, 0.0, 0.0)) -> Estimate:
    """An estimate whose Â⁺ is the identity (6 × 6): a task's Jacobian is then its L, which
    the finite differences of the platform twist check."""
    s = np.asarray(distances, dtype=float)
    wp = Waypoint(time=0.0, position=desired[:3, 3], rotation=desired[:3, :3],
                  velocity=np.asarray(velocity, dtype=float))
    return Estimate(0.0, pose, np.eye(6), np.eye(6), np.zeros((6, 0)), 6, np.ones(6), s,
                    np.ones(s.size, bool) if usable is None else np.asarray(usable), wp,
                    desired, phase)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("beam", ["ray", "normal"])
def test_distance_task_compute_matches_fd(seed: int, beam: str) -> None:
    """The full model's compute(): J1 (at Â⁺ = I) is the FD Jacobian of the running sensor
    model on a tilted plane; the constant model's is eq. (4)."""
    rng = np.random.default_rng(seed)
    task = DistanceTask(SENSORS, model="full", beam=beam)
    pose, point_w, normal_w = plane_setup(rng)
    dist = lambda t: sensor_distances(t, SENSORS, task.sensor_axis, point_w, normal_w, beam)
    value = task.compute(identity_estimate(pose, dist(pose), pose))
    np.testing.assert_allclose(value.jacobian, fd_jacobian(dist, pose), atol=FD_TOL)
    np.testing.assert_allclose(value.error, dist(pose) - 0.2)
    assert value.regulated is value.error
    np.testing.assert_array_equal(task.compute_jacobian(identity_estimate(pose, dist(pose),
                                                                          pose)),
                                  value.jacobian)
    constant = DistanceTask(SENSORS, beam=beam).compute(identity_estimate(pose, dist(pose), pose))
    np.testing.assert_array_equal(constant.jacobian, DistanceTask(SENSORS).interaction_matrix())


def test_full_distance_task_falls_back_on_eq4_for_distances_no_plane_gives() -> None:
    task = DistanceTask(SENSORS, model="full", beam="normal")
    pose = sp.make_pose(R_UPRIGHT, [0.6, 0.5, 0.5])
    crease = np.array([0.1, 0.3, 0.1])  # differences larger than the baseline
    with pytest.raises(ModelError):
        task.interaction_matrix(crease)
    value = task.compute(identity_estimate(pose, crease, pose))
    np.testing.assert_array_equal(value.jacobian, DistanceTask(SENSORS).interaction_matrix())


@pytest.mark.parametrize("lost", [0, 1, 2])
def test_centroid_task_matches_fd_of_the_mean_distance(lost: int) -> None:
    """With sensor ``lost`` out, T1 is the mean distance of the others: its row is the FD
    Jacobian of that mean on a plane parallel to the platform (eq. 4 is exact there)."""
    pose = sp.make_pose(R_UPRIGHT, [0.6, 0.5, 0.6])
    point_w, normal_w = np.array([0.5, 0.6, 0.35]), np.array([0.0, 0.0, -1.0])
    usable = np.arange(3) != lost
    task = CentroidDistanceTask(DistanceTask(SENSORS))
    mean = lambda t: np.array([sensor_distances(t, SENSORS, np.array([0.0, 0.0, 1.0]), point_w,
                                                normal_w, "ray")[usable].mean()])
    s = sensor_distances(pose, SENSORS, np.array([0.0, 0.0, 1.0]), point_w, normal_w, "ray")
    value = task.compute(identity_estimate(pose, s, pose, usable=usable))
    assert value.jacobian.shape == (1, 6)
    np.testing.assert_allclose(value.jacobian, fd_jacobian(mean, pose), atol=FD_TOL)
    np.testing.assert_allclose(value.error, mean(pose) - 0.2)


@pytest.mark.parametrize("seed", range(4))
def test_pose_task_compute_matches_fd_and_adds_the_feedforward_on_the_path(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pose = sp.make_pose(R_UPRIGHT @ random_rotation(rng, 0.5), rng.uniform(0.2, 0.8, 3))
    desired = sp.make_pose(R_UPRIGHT @ random_rotation(rng, 0.3), rng.uniform(0.2, 0.8, 3))
    v = rng.normal(size=3) * 0.04
    task = PoseTask(feedforward_gain=0.5)
    hold = task.compute(identity_estimate(pose, [0.2] * 3, desired, velocity=v))
    err = lambda t: PoseTask().error(t, desired)
    np.testing.assert_allclose(hold.jacobian, fd_jacobian(err, pose), atol=FD_TOL)
    np.testing.assert_allclose(hold.error, err(pose))
    np.testing.assert_array_equal(hold.regulated, hold.error)           # no feed-forward
    path = task.compute(identity_estimate(pose, [0.2] * 3, desired, phase="path", velocity=v))
    np.testing.assert_array_equal(path.error, hold.error)                # e2 is logged as is
    np.testing.assert_allclose(path.regulated, np.concatenate((hold.error[:3] - v / 0.5,
                                                               hold.error[3:])))
    off = PoseTask().compute(identity_estimate(pose, [0.2] * 3, desired, phase="path",
                                               velocity=v))
    np.testing.assert_array_equal(off.regulated, off.error)
    assert isinstance(off, TaskValue)
    with pytest.raises(ModelError, match="feedforward_gain"):
        PoseTask(feedforward_gain=0.0)


# -- DistanceTask: the nearest echo in a cone ----------------------------------------------------


def cone_distances(pose, positions, axis, point_w, normal_w, cone):
    """The nearest echo within a cone of half-angle ``cone`` about each beam axis, from a plane:
    the perpendicular distance while the plane's tilt against the beam θ ≤ α, else the
    distance along the cone's edge ray, s⊥ / cos(θ − α) (as sim/sensors/distance.py)."""
    r, t = pose[:3, :3], pose[:3, 3]
    origins = positions @ r.T + t
    gap = (point_w - origins) @ normal_w
    theta = np.arccos(np.clip(normal_w @ (r @ axis), -1.0, 1.0))
    return gap / np.cos(np.maximum(theta - cone, 0.0))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("cone_deg", [4.0, 10.0])
def test_cone_model_matches_fd_on_both_sides_of_the_cone(seed: int, cone_deg: float) -> None:
    """Tilts from 0 to 0.5 rad: within the cone (the normal model) and past it (the edge ray,
    whose direction turns with the platform: the envelope theorem makes the fixed-ray rate
    exact)."""
    rng = np.random.default_rng(seed)
    cone = np.radians(cone_deg)
    positions = SENSORS + rng.normal(size=(3, 3)) * [0.01, 0.01, 0.005]
    pose, point_w, normal_w = plane_setup(rng, tilt=0.5 if seed % 2 else 0.04)
    axis = np.array([0.0, 0.0, 1.0])
    dist = lambda t: cone_distances(t, positions, axis, point_w, normal_w, cone)
    s = dist(pose)
    normals = np.tile(pose[:3, :3].T @ normal_w, (3, 1))
    got = distance_interaction_matrix(positions, normals, s, axis, beam="normal", cone=cone)
    np.testing.assert_allclose(got, fd_jacobian(dist, pose), atol=FD_TOL)


def test_cone_model_is_the_normal_model_within_the_cone_and_not_past_it() -> None:
    # A ramp rising ahead of sensor 0 (x_p = 0.06 m): its normal into the surface turned from
    # z_p towards x_p.
    n_in = sp.rotation_about([0.0, 1.0, 0.0], np.radians(3.0)) @ np.array([0.0, 0.0, 1.0])
    n_out = sp.rotation_about([0.0, 1.0, 0.0], np.radians(25.0)) @ np.array([0.0, 0.0, 1.0])
    s = np.array([0.2, 0.21, 0.19])
    cone = np.radians(4.0)
    for n, same in ((n_in, True), (n_out, False)):
        normal = distance_interaction_matrix(SENSORS, n, s, beam="normal")
        coned = distance_interaction_matrix(SENSORS, n, s, beam="normal", cone=cone)
        assert np.allclose(normal, coned, atol=1e-15) == same
    # Past the cone the lever s·e dominates the rotation term of the leading beam: over a
    # 25° ramp, pitching does not lift the reading as eq. (4) says (opposite signs here).
    coned = distance_interaction_matrix(SENSORS, n_out, s, beam="normal", cone=cone)
    eq4 = DistanceTask(SENSORS).interaction_matrix()
    assert coned[0, 4] * eq4[0, 4] < 0.0


def test_nearest_echo_rays_clamp_the_normal_into_the_cone() -> None:
    from cdprfollow.control.tasks import nearest_echo_rays
    axis = np.array([0.0, 0.0, 1.0])
    cone = np.radians(4.0)
    near = sp.rotation_about([0.0, 1.0, 0.0], np.radians(2.0)) @ axis
    far = sp.rotation_about([0.0, 1.0, 0.0], np.radians(20.0)) @ axis
    np.testing.assert_allclose(nearest_echo_rays(axis, near, cone), near)
    edge = nearest_echo_rays(axis, far, cone)
    np.testing.assert_allclose(edge, sp.rotation_about([0.0, 1.0, 0.0], cone) @ axis,
                               atol=1e-15)
    rays = nearest_echo_rays(np.tile(axis, (2, 1)), np.vstack((near, far)), cone)
    np.testing.assert_allclose(rays, np.vstack((near, edge)))


def test_cone_model_input_checks() -> None:
    n = np.array([0.0, 0.0, 1.0])
    with pytest.raises(ModelError, match="cone"):
        distance_interaction_matrix(SENSORS, n, np.full(3, 0.2), beam="normal", cone=2.0)
    with pytest.raises(ModelError, match="distances"):
        distance_interaction_matrix(SENSORS, n, beam="normal", cone=0.07)


@given(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=6), st.floats(0.0, 0.6),
       st.floats(0.05, 0.5))
@settings(max_examples=100, deadline=None, derandomize=True)
def test_turn_limited_slows_the_turn_and_keeps_the_height(r: list, tilt: float,
                                                          max_rate: float) -> None:
    """The mean of r (the height's rate) is kept; its differences (the turn) are scaled by
    max_rate / (λ1 θ) where λ1 θ exceeds max_rate, and untouched otherwise."""
    from cdprfollow.control.tasks import turn_limited
    lam = 1.15
    got = turn_limited(r, tilt, lam, max_rate)
    r = np.asarray(r)
    assert got.mean() == pytest.approx(r.mean(), abs=1e-15)
    scale = min(1.0, max_rate / (lam * tilt)) if tilt > 0 else 1.0
    np.testing.assert_allclose(got - got.mean(), scale * (r - r.mean()), atol=1e-15)


def test_turn_limited_refuses_bad_inputs_and_leaves_small_tilts_alone() -> None:
    from cdprfollow.control.tasks import turn_limited
    r = np.array([0.01, -0.02, 0.03])
    np.testing.assert_array_equal(turn_limited(r, 0.1, 1.15, 0.15), r)   # 0.115 rad/s
    np.testing.assert_array_equal(turn_limited(r, 0.3, 1.15, np.inf), r)
    for tilt, lam, rate in ((-0.1, 1.0, 0.1), (np.nan, 1.0, 0.1), (0.1, 0.0, 0.1),
                            (0.1, 1.0, 0.0)):
        with pytest.raises(ModelError, match="turn_limited"):
            turn_limited(r, tilt, lam, rate)
