"""Tension distribution on arrays (model.tensions): feasibility margin and projection.

Properties, not values: the max-margin tensions balance and keep the margin from both
limits; no balancing distribution has a larger margin; the distribution is the admissible
balancing vector closest to the reference. Checked for 6, 7, 8 cables (unique tensions, the
generic vertex solve, the 3×3 Cramer one) and 10 cables (too many vertices: HiGHS).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from cdprfollow.errors import InfeasibleError, ModelError
from cdprfollow.model import cables, tensions
from cdprfollow.model import spatial as sp

T_MIN, T_MAX = 0.0, 80.0


def _problem(m: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A and gravity's wrench of a suspended m-cable robot: a ring of pulleys 1.2 m up, a
    0.2 m platform with anchors alternately on its top and bottom faces, near level."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0.0, 2 * np.pi, m, endpoint=False) + rng.normal(size=m) * 0.05
    exits = np.column_stack([0.6 + 0.6 * np.cos(ang), 0.6 + 0.6 * np.sin(ang),
                             np.full(m, 1.2)])
    twist = np.where(np.arange(m) % 2 == 0, 0.4, -0.4)  # crossing pattern: yaw is held
    anchors = np.column_stack([0.1 * np.cos(ang + twist), -0.1 * np.sin(ang + twist),
                               np.where(np.arange(m) % 2 == 0, -0.12, 0.0)])
    r = sp.so3_exp(rng.normal(size=3) * 0.03) @ np.diag([1.0, -1.0, -1.0])
    _, _, u = cables.cable_vectors(exits, anchors, r, np.array([0.6, 0.6, 0.5]))
    a = cables.jacobian_rows(cables.row_map(anchors), u)
    f = np.array([0.0, 0.0, -5.0 * 9.81]) @ r  # 5 kg, Rᵀ m g
    return a, np.concatenate([f, np.cross([0.0, 0.01, -0.06], f)])


def _lp_margin(a: np.ndarray, g: np.ndarray) -> float:
    m = a.shape[0]
    res = linprog(np.r_[np.zeros(m), -1.0],
                  A_ub=np.vstack([np.hstack([np.eye(m), np.ones((m, 1))]),
                                  np.hstack([-np.eye(m), np.ones((m, 1))])]),
                  b_ub=np.r_[np.full(m, T_MAX), np.full(m, -T_MIN)],
                  A_eq=np.hstack([a.T, np.zeros((6, 1))]), b_eq=g,
                  bounds=[(None, None)] * (m + 1), method="highs")
    return float(res.x[-1]) if res.status == 0 else -np.inf


@pytest.mark.parametrize("m", [7, 8, 10])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_max_margin_distribution_balances_within_its_margin(m: int, seed: int) -> None:
    a, g = _problem(m, seed)
    feas = tensions.tension_feasibility(a, g, T_MIN, T_MAX)
    t, s = feas.tensions, feas.margin
    np.testing.assert_allclose(a.T @ t, g, rtol=0, atol=1e-9 * 50)
    assert s > 0.0  # a feasible pose: the property is not vacuous
    assert np.all(t >= T_MIN + s - 1e-9) and np.all(t <= T_MAX - s + 1e-9)
    assert s == pytest.approx(_lp_margin(a, g), abs=1e-7)
    assert feas.feasible == (s >= 0.0)
    assert tensions.tension_feasibility(a, g, T_MIN, T_MAX, margin=s + 1e-3).feasible is False


@pytest.mark.parametrize("m", [7, 8, 10])
def test_the_distribution_is_the_closest_admissible_balancing_vector(m: int) -> None:
    a, g = _problem(m, 3)
    rng = np.random.default_rng(m)
    ref = rng.uniform(-20.0, 100.0, m)  # outside the limits on purpose
    t = tensions.tension_distribution(a, g, T_MIN, T_MAX, ref)
    np.testing.assert_allclose(a.T @ t, g, rtol=0, atol=1e-8)
    assert np.all(t >= T_MIN) and np.all(t <= T_MAX)
    # Any other admissible balancing vector is farther from the reference: sample the
    # segment to the max-margin point and random points of the polytope.
    t_p, n = tensions.balancing_tensions(a, g)
    others = [tensions.tension_feasibility(a, g, T_MIN, T_MAX).tensions]
    for _ in range(2000):
        cand = t_p + n @ rng.normal(size=n.shape[1]) * 20.0
        if np.all(cand >= T_MIN) and np.all(cand <= T_MAX):
            others.append(cand)
    assert len(others) > 10
    best = np.linalg.norm(t - ref)
    for other in others:
        for lam in (0.1, 0.5, 1.0):
            assert best <= np.linalg.norm((1 - lam) * t + lam * other - ref) + 1e-9


def test_six_cables_have_one_distribution() -> None:
    a, g = _problem(6, 4)
    t_p, n = tensions.balancing_tensions(a, g)
    assert n.shape == (6, 0)
    feas = tensions.tension_feasibility(a, g, T_MIN, T_MAX)  # HiGHS: no null space
    np.testing.assert_allclose(feas.tensions, t_p, atol=1e-7)
    if feas.feasible:
        np.testing.assert_allclose(tensions.tension_distribution(a, g, T_MIN, T_MAX), t_p,
                                   atol=1e-12)
    with pytest.raises(InfeasibleError, match="unique balancing tensions"):
        tensions.tension_distribution(a, 10.0 * g, T_MIN, T_MAX)


def test_infeasible_and_singular_poses() -> None:
    a, g = _problem(8, 5)
    with pytest.raises(InfeasibleError, match="not wrench-feasible"):
        tensions.tension_distribution(a, 20.0 * g, T_MIN, T_MAX)  # 100 kg on 80 N cables
    assert tensions.tension_feasibility(a, 20.0 * g, T_MIN, T_MAX).margin < 0.0
    flat = a.copy()
    flat[:, 2] = 0.0  # no cable can lift: g outside the range of Aᵀ
    feas = tensions.tension_feasibility(flat, g, T_MIN, T_MAX)
    assert feas.margin == -np.inf and not feas.feasible
    with pytest.raises(InfeasibleError, match="rank"):
        tensions.tension_distribution(flat, g, T_MIN, T_MAX)
    with pytest.raises(ModelError, match="margin must be finite"):
        tensions.tension_feasibility(a, g, T_MIN, T_MAX, margin=np.nan)


def test_the_projection_is_exact_on_a_box() -> None:
    """Projecting onto the unit box is clipping."""
    g = np.vstack([np.eye(3), -np.eye(3)])
    h = np.ones(6)
    z0 = np.array([3.0, -0.2, -5.0])
    z = tensions.project_polytope(z0, np.zeros(3), g, h)
    np.testing.assert_allclose(z, np.clip(z0, -1.0, 1.0), atol=1e-12)
