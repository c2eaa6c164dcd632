"""Group identities of the SO(3)/SE(3) layer, including near θ = 0 and θ = π."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cdprfollow.model import spatial as sp

vec3 = arrays(np.float64, 3, elements=st.floats(-3.0, 3.0))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def test_skew_is_cross_product() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(sp.skew(a) @ b, np.cross(a, b))
    np.testing.assert_allclose(sp.unskew(sp.skew(a)), a)


@given(vec3)
@settings(max_examples=200, deadline=None)
def test_exp_is_rotation_and_log_inverts_it(w: np.ndarray) -> None:
    r = sp.so3_exp(w)
    assert sp.is_rotation(r, tol=1e-9)
    theta = np.linalg.norm(w)
    if theta < np.pi - 1e-6:
        np.testing.assert_allclose(sp.so3_log(r), w, atol=1e-9)
    np.testing.assert_allclose(sp.so3_exp(sp.so3_log(r)), r, atol=1e-9)


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3, 1.0, np.pi - 1e-2,
                                   np.pi - 1e-4, np.pi - 1e-7, np.pi])
def test_exp_log_round_trip_at_the_edges(theta: float) -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        r = sp.so3_exp(theta * u)
        w = sp.so3_log(r)
        np.testing.assert_allclose(sp.so3_exp(w), r, atol=1e-9)
        assert np.linalg.norm(w) == pytest.approx(theta, abs=1e-7)
        if theta < np.pi - 1e-3:
            np.testing.assert_allclose(w, theta * u, atol=1e-8)


def test_log_of_random_rotations() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        r = random_rotation(rng)
        np.testing.assert_allclose(sp.so3_exp(sp.so3_log(r)), r, atol=1e-9)


def test_l_theta_u_matches_finite_differences() -> None:
    """d(θu)/dt = L_θu ω for R(t) = R exp(t[ω]×) (ω in the current frame)."""
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(50):
        r = sp.so3_exp(rng.uniform(-1, 1, size=3) * rng.uniform(0, 2.8) / np.sqrt(3))
        tu = sp.so3_log(r)
        lmat = sp.l_theta_u(tu)
        num = np.zeros((3, 3))
        for k in range(3):
            w = np.zeros(3)
            w[k] = h
            num[:, k] = (sp.so3_log(r @ sp.so3_exp(w)) - sp.so3_log(r @ sp.so3_exp(-w))) / (2 * h)
        np.testing.assert_allclose(lmat, num, atol=1e-6)
    np.testing.assert_allclose(sp.l_theta_u(np.zeros(3)), np.eye(3))


def test_se3_group_identities() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        a = sp.se3_exp(rng.normal(size=6))
        b = sp.se3_exp(rng.normal(size=6))
        np.testing.assert_allclose(sp.se3_compose(a, sp.se3_inv(a)), np.eye(4), atol=1e-12)
        np.testing.assert_allclose(sp.se3_inv(sp.se3_compose(a, b)),
                                   sp.se3_compose(sp.se3_inv(b), sp.se3_inv(a)), atol=1e-12)
        xi = rng.normal(size=6) * 0.5
        np.testing.assert_allclose(sp.se3_log(sp.se3_exp(xi)), xi, atol=1e-9)


def test_integrate_twist_is_exact_for_constant_twist() -> None:
    """Many small steps of a constant body twist equal one large step (exact exponential)."""
    rng = np.random.default_rng(5)
    t0 = sp.se3_exp(rng.normal(size=6))
    xi = np.array([0.1, -0.2, 0.05, 0.3, -0.1, 0.7])
    t_small = t0
    for _ in range(100):
        t_small = sp.integrate_twist(t_small, xi, 0.01)
    np.testing.assert_allclose(t_small, sp.integrate_twist(t0, xi, 1.0), atol=1e-12)


def test_integrate_twist_body_velocity_matches_derivative() -> None:
    """The body twist is (Rᵀ ṗ, ω) with Ṙ = R [ω]×."""
    rng = np.random.default_rng(6)
    t0 = sp.se3_exp(rng.normal(size=6))
    xi = rng.normal(size=6)
    h = 1e-6
    d = (sp.integrate_twist(t0, xi, h) - sp.integrate_twist(t0, xi, -h)) / (2 * h)
    r = t0[:3, :3]
    np.testing.assert_allclose(r.T @ d[:3, 3], xi[:3], atol=1e-6)
    np.testing.assert_allclose(sp.unskew(r.T @ d[:3, :3]), xi[3:], atol=1e-6)


def test_adjoint_maps_twists() -> None:
    rng = np.random.default_rng(7)
    t_ab = sp.se3_exp(rng.normal(size=6))
    xi_b = rng.normal(size=6)
    hat = np.zeros((4, 4))
    hat[:3, :3] = sp.skew(xi_b[3:])
    hat[:3, 3] = xi_b[:3]
    hat_a = t_ab @ hat @ sp.se3_inv(t_ab)
    xi_a = np.concatenate([hat_a[:3, 3], sp.unskew(hat_a[:3, :3])])
    np.testing.assert_allclose(sp.adjoint(t_ab) @ xi_b, xi_a, atol=1e-12)


def test_rotation_about_rejects_zero_axis() -> None:
    with pytest.raises(ValueError, match="non-zero"):
        sp.rotation_about([0, 0, 0], 1.0)


def test_quaternion_round_trip() -> None:
    rng = np.random.default_rng(8)
    for _ in range(200):
        r = random_rotation(rng)
        q = sp.quaternion_from_rotation(r)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(sp.rotation_from_quaternion(q), r, atol=1e-12)
    for r in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0])):
        np.testing.assert_allclose(sp.rotation_from_quaternion(sp.quaternion_from_rotation(r)),
                                   r, atol=1e-12)
