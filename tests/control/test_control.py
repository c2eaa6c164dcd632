"""The fusion laws: priority, rank deficiency, batching, N tasks, saturation.

Test matrices are built as in the paper, J1 = L1 A⁺ and J2 = L2 A⁺ (eq. 16, 19), with A the
8 × 6 forward Jacobian (eq. 14) of an ACROBOT-like robot (docs/design.md §3 exit points, anchors
on the paper's 0.18 × 0.18 × 0.15 m platform) at random poses, L1 from eq. (4) with random
sensor layouts and L2 = blockdiag(ʷR_p, L_θu). Then J2 P1 has rank 3 of 6 with round-off
singular values, the case the truncated pseudo-inverse exists for.

Tolerances. A backward-stable solve returns the exact solution of a problem perturbed by
O(eps) relative to its data, so a residual such as J1 l̇ + λ1 e1 is bounded by
c·eps·(‖J1‖‖l̇‖ + λ1‖e1‖) with c a small multiple of the dimension (we take c = 64); where two
algorithms are compared, their difference is bounded by the forward error of each, which the
condition numbers amplify (see `agreement_tol`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdprfollow import control
from cdprfollow.control import batch
from cdprfollow.model import spatial as sp
from cdprfollow.errors import ModelError

EPS = np.finfo(float).eps
C_DIM = 64.0
R_UPRIGHT = np.diag([1.0, -1.0, -1.0])

EXITS = np.array([(0.095, 0.040, 1.165), (0.045, 0.100, 1.165), (0.045, 1.040, 1.165),
                  (0.095, 1.095, 1.165), (1.035, 1.095, 1.165), (1.085, 1.040, 1.165),
                  (1.090, 0.095, 1.165), (1.035, 0.045, 1.165)])
_CASPR = np.array([(0.306, 0.0, 0.137), (0.0, 0.327, 0.013), (0.0, 0.025, 0.137),
                   (0.302, 0.354, 0.011), (0.013, 0.354, 0.138), (0.329, 0.025, 0.012),
                   (0.328, 0.332, 0.137), (0.028, 0.0, 0.012)])
# Same crossing pattern on the paper's platform; F_p: origin at the bottom centre, z down.
ANCHORS = np.column_stack((_CASPR[:, 0] / 0.33 * 0.18 - 0.09,
                           -(_CASPR[:, 1] / 0.35 * 0.18 - 0.09),
                           np.where(_CASPR[:, 2] > 0.07, -0.15, 0.0)))

seeds = st.integers(0, 2**32 - 1)
PROPS = settings(max_examples=60, deadline=None, derandomize=True)


def forward_jacobian(pose: np.ndarray) -> np.ndarray:
    """A (8 × 6), eq. (14): rows (u_iᵀ, (b_i × u_i)ᵀ) in F_p, u_i from exit point to anchor."""
    r, t = pose[:3, :3], pose[:3, 3]
    d = ANCHORS @ r.T + t - EXITS
    u = (d / np.linalg.norm(d, axis=1, keepdims=True)) @ r
    return np.hstack((u, np.cross(ANCHORS, u)))


def random_problem(rng: np.random.Generator, error_scale: float = 1.0):
    """(J1, e1, J2, e2, pose data) of a realistic GPM step at a random pose."""
    rotation = R_UPRIGHT @ sp.so3_exp(rng.normal(size=3) * 0.15)
    pose = sp.make_pose(rotation, [0.6, 0.6, 0.5] + rng.uniform(-0.15, 0.15, 3))
    a_pinv = np.linalg.pinv(forward_jacobian(pose))
    xy = rng.uniform(-0.08, 0.08, (3, 2))
    while abs(np.linalg.det(np.column_stack((xy, np.ones(3))))) < 1e-3:
        xy = rng.uniform(-0.08, 0.08, (3, 2))
    l1 = np.column_stack((np.zeros((3, 2)), -np.ones(3), -xy[:, 1], xy[:, 0], np.zeros(3)))
    l2 = np.zeros((6, 6))
    l2[:3, :3] = rotation
    l2[3:, 3:] = sp.l_theta_u(rng.normal(size=3) * 0.3)
    e1 = rng.normal(size=3) * 0.01 * error_scale
    e2 = rng.normal(size=6) * 0.05 * error_scale
    return l1 @ a_pinv, e1, l2 @ a_pinv, e2


def kernel_basis(j: np.ndarray, rtol: float = control.DEFAULT_RTOL) -> np.ndarray:
    _, s, vt = np.linalg.svd(j)
    rank = int(np.count_nonzero(s > rtol * s[0])) if s.size and s[0] > 0 else 0
    return vt[rank:].T


def reference_gpm(j1, e1, j2, e2, lam, ratio, rank2=None):
    """Eq. (23) by explicit truncated pseudo-inverses (optionally J2 P1 at a forced rank).

    P1 is built as N Nᵀ from a kernel basis: I − J1⁺ J1 is round-off when ker J1 = {0}, and a
    relative threshold on J2 (I − J1⁺ J1) would then invert that round-off.
    """
    j1p = control.truncated_pinv(j1)
    n = kernel_basis(j1)
    p1 = n @ n.T
    m = j2 @ p1
    if rank2 is None:
        mp = control.truncated_pinv(m)
    else:
        u, s, vt = np.linalg.svd(m)
        mp = vt[:rank2].T @ np.diag(1 / s[:rank2]) @ u[:, :rank2].T
    return -lam * (j1p @ e1 + mp @ (ratio * e2 - j2 @ j1p @ e1))


def sv_range(m: np.ndarray, rtol: float = control.DEFAULT_RTOL) -> tuple[float, float]:
    """(σ_max, smallest kept σ) of m under the truncation rule."""
    s = np.linalg.svd(m, compute_uv=False)
    kept = s[s > rtol * s[0]]
    return float(s[0]), float(kept[-1])


def natural_scale(j1, e1, j2, e2, lam, ratio) -> float:
    """λ1 (‖e1‖/σ_min(J1) + ‖ẽ2‖/σ_min(J2 N)): the size the command can have."""
    _, s1 = sv_range(j1)
    x1 = control.truncated_pinv(j1) @ e1
    m = j2 @ kernel_basis(j1)
    _, s2 = sv_range(m)
    return lam * (np.linalg.norm(e1) / s1 + np.linalg.norm(ratio * e2 - j2 @ x1) / s2)


def agreement_tol(j1, e1, j2, e2, lam, ratio) -> float:
    """Bound on the difference of two backward-stable evaluations of eq. (23).

    The kernel basis of J1 carries a relative error eps·κ(J1); the second-level least squares
    amplifies a relative data error by κ(J2 N) on the solution and κ(J2 N)² on the part of ẽ2
    it cannot reach (Wedin). Scaled by the command's natural size.
    """
    smax1, smin1 = sv_range(j1)
    smax2, smin2 = sv_range(j2 @ kernel_basis(j1))
    k1, k2 = smax1 / smin1, smax2 / smin2
    return C_DIM * EPS * k1 * k2 * k2 * natural_scale(j1, e1, j2, e2, lam, ratio)


# -- truncated_pinv -----------------------------------------------------------------------------


def test_truncated_pinv_matches_pinv_when_well_conditioned() -> None:
    m = np.random.default_rng(0).normal(size=(4, 7))
    np.testing.assert_allclose(control.truncated_pinv(m), np.linalg.pinv(m), atol=1e-13)


def test_truncated_pinv_drops_round_off_singular_values() -> None:
    rng = np.random.default_rng(1)
    m = rng.normal(size=(6, 3)) @ rng.normal(size=(3, 5))          # rank 3
    p = control.truncated_pinv(m)
    # Penrose conditions at rank 3, and a bounded norm 1/σ_3.
    np.testing.assert_allclose(m @ p @ m, m, atol=1e-12)
    np.testing.assert_allclose(p @ m @ p, p, atol=1e-12)
    np.testing.assert_allclose((m @ p).T, m @ p, atol=1e-12)
    s = np.linalg.svd(m, compute_uv=False)
    assert np.linalg.norm(p, 2) <= (1 + 1e-9) / s[2]


@pytest.mark.parametrize("shape", [(0, 3), (3, 0), (2, 4)])
def test_truncated_pinv_of_empty_or_zero_is_zero(shape: tuple[int, int]) -> None:
    out = control.truncated_pinv(np.zeros(shape))
    assert out.shape == shape[::-1] and not out.any()


def test_truncated_pinv_validation() -> None:
    with pytest.raises(ModelError, match="2-D"):
        control.truncated_pinv(np.ones(3))
    with pytest.raises(ModelError, match="finite"):
        control.truncated_pinv([[1.0, np.nan]])
    with pytest.raises(ModelError, match="rtol"):
        control.truncated_pinv(np.eye(2), rtol=1.5)


# -- gpm_velocity: the paper's law --------------------------------------------------------------


@given(seeds, st.floats(0.05, 5.0), st.floats(0.05, 20.0), st.floats(1e-3, 1e3))
@PROPS
def test_primary_task_is_exact_whatever_e2(seed: int, lam: float, ratio: float,
                                           e2_scale: float) -> None:
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    e2 = e2 * e2_scale
    out = control.gpm_velocity(j1, e1, j2, e2, lam, ratio)
    tol = C_DIM * EPS * (np.linalg.norm(j1, 2) * np.linalg.norm(out) + lam * np.linalg.norm(e1))
    assert np.linalg.norm(j1 @ out + lam * e1) <= tol


@given(seeds, st.floats(0.05, 5.0), st.floats(0.05, 20.0))
@PROPS
def test_secondary_task_is_achieved_when_it_does_not_conflict(seed: int, lam: float,
                                                              ratio: float) -> None:
    """J2 rows orthogonal to J1's row space (k2 = 3 ≤ dim ker J1 = 5): ė2 = −λ1 r_λ e2."""
    rng = np.random.default_rng(seed)
    j1, e1, _, _ = random_problem(rng)
    n = kernel_basis(j1)
    j2 = rng.normal(size=(3, n.shape[1])) @ n.T
    e2 = rng.normal(size=3)
    out = control.gpm_velocity(j1, e1, j2, e2, lam, ratio)
    smax, smin = sv_range(j2)
    tol = C_DIM * EPS * (smax / smin) * (np.linalg.norm(j2, 2) * np.linalg.norm(out)
                                         + lam * ratio * np.linalg.norm(e2))
    assert np.linalg.norm(j2 @ out + lam * ratio * e2) <= tol
    assert np.linalg.norm(j1 @ out + lam * e1) <= C_DIM * EPS * (
        np.linalg.norm(j1, 2) * np.linalg.norm(out) + lam * np.linalg.norm(e1))


@given(seeds)
@PROPS
def test_matches_explicit_truncated_pinv_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    out = control.gpm_velocity(j1, e1, j2, e2, 0.9, 1.7)
    ref = reference_gpm(j1, e1, j2, e2, 0.9, 1.7)
    assert np.linalg.norm(out - ref) <= agreement_tol(j1, e1, j2, e2, 0.9, 1.7)


def test_j2p1_is_rank_3_and_numpy_default_pinv_explodes() -> None:
    """The reason for the truncation: numpy's default threshold keeps round-off directions."""
    rng = np.random.default_rng(2023)
    exploded = 0
    for _ in range(20):
        j1, e1, j2, e2 = random_problem(rng)
        s = np.linalg.svd(j2 @ kernel_basis(j1), compute_uv=False)
        assert s[2] > 1e-3 * s[0] and s[3] < 1e-12 * s[0]           # rank 3 of 5 (k2 = 6)
        out = control.gpm_velocity(j1, e1, j2, e2, 1.0, 1.0)
        exact = reference_gpm(j1, e1, j2, e2, 1.0, 1.0, rank2=3)
        assert np.linalg.norm(out - exact) <= agreement_tol(j1, e1, j2, e2, 1.0, 1.0)
        j1p = np.linalg.pinv(j1)
        p1 = np.eye(8) - j1p @ j1
        textbook = -(j1p @ e1 + np.linalg.pinv(j2 @ p1) @ (e2 - j2 @ j1p @ e1))
        exploded += np.linalg.norm(textbook) > 1e3 * np.linalg.norm(exact)
    assert exploded >= 5


@given(seeds, st.sampled_from(["j1_duplicate_row", "j1_rank_1", "j2_zero_rows",
                               "j2_row_in_j1_row_space"]))
@PROPS
def test_bounded_on_rank_deficient_input(seed: int, case: str) -> None:
    """Finite output, never above the bound set by the smallest kept singular values."""
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    if case == "j1_duplicate_row":
        j1[2] = j1[1] * (1 + 1e-13)
        e1[2] = e1[1]
    elif case == "j1_rank_1":
        j1 = np.outer(rng.normal(size=3), j1[0])
    elif case == "j2_zero_rows":
        j2[3:] = 0.0
    else:
        j2[0] = j1[0]                     # a direction T1 owns: J2 N loses a row to round-off
    out = control.gpm_velocity(j1, e1, j2, e2, 1.0, 1.0)
    assert np.all(np.isfinite(out))
    assert np.linalg.norm(out) <= (1 + 1e-6) * natural_scale(j1, e1, j2, e2, 1.0, 1.0)


@given(seeds)
@PROPS
def test_zero_errors_give_zero_command(seed: int) -> None:
    j1, _, j2, _ = random_problem(np.random.default_rng(seed))
    out = control.gpm_velocity(j1, np.zeros(3), j2, np.zeros(6), 1.0, 2.0)
    assert np.all(out == 0.0)


def test_general_shapes_and_degenerate_kernels() -> None:
    rng = np.random.default_rng(5)
    for k1, k2, m in [(1, 1, 4), (3, 2, 3), (4, 2, 3), (2, 7, 8), (5, 1, 8)]:
        j1, j2 = rng.normal(size=(k1, m)), rng.normal(size=(k2, m))
        e1, e2 = rng.normal(size=k1), rng.normal(size=k2)
        out = control.gpm_velocity(j1, e1, j2, e2, 0.7, 1.3)
        ref = reference_gpm(j1, e1, j2, e2, 0.7, 1.3)
        np.testing.assert_allclose(out, ref, atol=1e-10 * (1 + np.linalg.norm(ref)))


def test_damping_acts_only_on_the_secondary_task() -> None:
    rng = np.random.default_rng(8)
    j1, e1, j2, e2 = random_problem(rng)
    plain = control.gpm_velocity(j1, e1, j2, e2, 1.0, 1.0)
    x1 = -control.truncated_pinv(j1) @ e1
    previous = np.linalg.norm(plain - x1)
    for damping in (1e-3, 1e-1, 1.0, 10.0):
        damped = control.gpm_velocity(j1, e1, j2, e2, 1.0, 1.0, damping=damping)
        np.testing.assert_allclose(j1 @ damped, -e1, atol=1e-12)
        assert np.linalg.norm(damped - x1) < previous       # DLS shrinks the secondary part
        previous = np.linalg.norm(damped - x1)
    tiny = control.gpm_velocity(j1, e1, j2, e2, 1.0, 1.0, damping=1e-12)
    np.testing.assert_allclose(tiny, plain, atol=1e-9 * np.linalg.norm(plain))


@pytest.mark.parametrize("where", ["J1", "e1", "J2", "e2"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises(where: str, bad: float) -> None:
    j1, e1, j2, e2 = random_problem(np.random.default_rng(0))
    args = {"J1": j1, "e1": e1, "J2": j2, "e2": e2}
    args[where] = args[where].copy()
    args[where].flat[1] = bad
    with pytest.raises(ModelError, match=where):
        control.gpm_velocity(args["J1"], args["e1"], args["J2"], args["e2"], 1.0, 1.0)


def test_non_finite_input_raises_where_it_cannot_reach_the_command() -> None:
    rng = np.random.default_rng(1)
    j1, e1, j2, e2 = random_problem(rng)
    e2 = e2.copy()
    e2[0] = np.nan
    with pytest.raises(ModelError, match="e2"):            # J2 = 0: e2 is multiplied by 0
        control.gpm_velocity(j1, e1, np.zeros_like(j2), e2, 1.0, 1.0)
    with pytest.raises(ModelError, match="e2"):            # J1 full column rank: no kernel
        control.gpm_velocity(np.eye(3), np.ones(3), np.ones((2, 3)), [np.nan, 0.0], 1.0, 1.0)
    with pytest.raises(ModelError, match="e1"):            # J1 = 0: e1 is multiplied by 0
        control.gpm_velocity(np.zeros((3, 8)), [np.inf, 0, 0], j2, np.zeros(6), 1.0, 1.0)
    with pytest.raises(ModelError, match="J2"):
        bad = j2.copy()
        bad[0, 0] = np.nan
        control.gpm_velocity(j1, e1, bad, e2 * 0, 1.0, 1.0, damping=0.1)


def test_overflow_raises_instead_of_returning_inf() -> None:
    j1, e1, j2, e2 = random_problem(np.random.default_rng(2))
    with pytest.raises(ModelError, match="overflow"), np.errstate(over="ignore"):
        control.gpm_velocity(j1, np.array([1.0, -1.0, 1.0]) * 1e308, j2, e2, 10.0, 1.0)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"J1": np.ones(8)}, "J1"),
        ({"J1": np.ones((3, 7))}, "J2"),
        ({"e1": np.ones(4)}, "e1"),
        ({"e2": np.ones(5)}, "e2"),
        ({"J2": np.ones((0, 8)), "e2": np.ones(0)}, "J2"),
        ({"lambda1": 0.0}, "lambda1"),
        ({"lambda1": np.nan}, "lambda1"),
        ({"gain_ratio": -1.0}, "gain_ratio"),
        ({"rtol": -1e-3}, "rtol"),
        ({"damping": -1.0}, "damping"),
    ],
)
def test_gpm_validation(change: dict, match: str) -> None:
    j1, e1, j2, e2 = random_problem(np.random.default_rng(0))
    args = {"J1": j1, "e1": e1, "J2": j2, "e2": e2, "lambda1": 1.0, "gain_ratio": 1.0}
    args.update(change)
    with pytest.raises(ModelError, match=match):
        control.gpm_velocity(**args)


# -- the batched form ---------------------------------------------------------------------------


def stack_problems(rng: np.random.Generator, b: int):
    problems = [random_problem(rng) for _ in range(b)]
    return [np.stack(x) for x in zip(*problems)], problems


@given(seeds)
@settings(max_examples=15, deadline=None, derandomize=True)
def test_batch_equals_single(seed: int) -> None:
    rng = np.random.default_rng(seed)
    (j1, e1, j2, e2), problems = stack_problems(rng, 16)
    # Include rank-deficient J1 and a zero problem.
    j1[3, 2] = j1[3, 1]
    e1[3, 2] = e1[3, 1]
    e1[5], e2[5] = 0.0, 0.0
    lam = rng.uniform(0.1, 3.0, 16)
    out = control.gpm_velocity_batch(j1, e1, j2, e2, lam, 1.5)
    for i in range(16):
        single = control.gpm_velocity(j1[i], e1[i], j2[i], e2[i], lam[i], 1.5)
        assert np.linalg.norm(out[i] - single) <= agreement_tol(j1[i], e1[i], j2[i], e2[i],
                                                                lam[i], 1.5) + 1e-300
    assert np.all(out[5] == 0.0)


def test_batch_fast_path_certifies_realistic_problems() -> None:
    """The vectorised path serves the realistic case; what it cannot certify falls back."""
    rng = np.random.default_rng(9)
    (j1, e1, j2, e2), _ = stack_problems(rng, 200)
    ones = np.ones(200)
    _, certified = batch._gpm_batch_orthogonal(j1, e1, j2, e2, ones, ones,
                                                 control.DEFAULT_RTOL)
    assert certified.mean() >= 0.95
    # Ill-conditioned or rank-deficient J1 is never certified (its SVD would truncate).
    bad = j1.copy()
    bad[:, 2] = bad[:, 1] + 1e-9 * bad[:, 0]
    _, certified = batch._gpm_batch_orthogonal(bad, e1, j2, e2, ones, ones,
                                                 control.DEFAULT_RTOL)
    assert not certified.any()


@pytest.mark.parametrize("n_bad", [3, 40])
def test_batch_fallback_matches_single(n_bad: int) -> None:
    """Uncertified problems, one by one (few) or as a stacked SVD (many), equal single calls."""
    rng = np.random.default_rng(10)
    (j1, e1, j2, e2), _ = stack_problems(rng, 50)
    j1[:n_bad, 2] = j1[:n_bad, 1] * (1 + 1e-12)            # rank 2 under the threshold
    out = control.gpm_velocity_batch(j1, e1, j2, e2, 0.7, 1.2)
    for i in range(50):
        single = control.gpm_velocity(j1[i], e1[i], j2[i], e2[i], 0.7, 1.2)
        assert np.linalg.norm(out[i] - single) <= agreement_tol(j1[i], e1[i], j2[i], e2[i],
                                                                0.7, 1.2)


def test_batch_damping_and_validation() -> None:
    rng = np.random.default_rng(4)
    (j1, e1, j2, e2), _ = stack_problems(rng, 4)
    out = control.gpm_velocity_batch(j1, e1, j2, e2, 1.0, 1.0, damping=0.3)
    for i in range(4):
        single = control.gpm_velocity(j1[i], e1[i], j2[i], e2[i], 1.0, 1.0, damping=0.3)
        assert np.linalg.norm(out[i] - single) <= agreement_tol(j1[i], e1[i], j2[i], e2[i],
                                                                1.0, 1.0)
    bad = e2.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ModelError, match=r"e2\[2\]"):
        control.gpm_velocity_batch(j1, e1, j2, bad, 1.0, 1.0)
    with pytest.raises(ModelError, match="lambda1"):
        control.gpm_velocity_batch(j1, e1, j2, e2, [1.0, 1.0, 0.0, 1.0], 1.0)
    with pytest.raises(ModelError, match="J2"):
        control.gpm_velocity_batch(j1, e1, j2[:3], e2, 1.0, 1.0)
    with pytest.raises(ModelError, match="e1"):
        control.gpm_velocity_batch(j1, e1[:, :2], j2, e2, 1.0, 1.0)


# -- the classic gradient projection ------------------------------------------------------------


def test_classic_gpm_is_the_projected_gradient_form() -> None:
    rng = np.random.default_rng(6)
    j1, e1, j2, e2 = random_problem(rng)
    out = control.classic_gpm_velocity(j1, e1, j2, e2, 0.8, 1.6)
    j1p = control.truncated_pinv(j1)
    p1 = np.eye(8) - j1p @ j1
    expected = -0.8 * j1p @ e1 - 1.6 * p1 @ control.truncated_pinv(j2) @ e2
    np.testing.assert_allclose(out, expected, atol=1e-12 * np.linalg.norm(expected))
    np.testing.assert_allclose(j1 @ out, -0.8 * e1, atol=1e-12)
    # It does not achieve T2 at the rate eq. (23) does when the tasks are coupled.
    gpm = control.gpm_velocity(j1, e1, j2, e2, 0.8, 2.0)
    lstsq = np.linalg.lstsq(j2 @ p1, -1.6 * e2 - j2 @ (-0.8 * j1p @ e1), rcond=1e-6)[0]
    best = np.linalg.norm(j2 @ p1 @ lstsq + 1.6 * e2 + j2 @ (-0.8 * j1p @ e1))
    assert np.linalg.norm(j2 @ gpm + 1.6 * e2) == pytest.approx(best, rel=1e-8)
    assert np.linalg.norm(j2 @ out + 1.6 * e2) > 1.01 * best


# -- the stack of tasks -------------------------------------------------------------------------


@given(seeds, st.floats(0.05, 5.0), st.floats(0.05, 20.0))
@PROPS
def test_two_level_stack_equals_gpm(seed: int, lam: float, ratio: float) -> None:
    j1, e1, j2, e2 = random_problem(np.random.default_rng(seed))
    gpm = control.gpm_velocity(j1, e1, j2, e2, lam, ratio)
    sot = control.stack_of_tasks([j1, j2], [-lam * e1, -lam * ratio * e2])
    assert np.linalg.norm(sot - gpm) <= 1e-10 * max(1.0, np.linalg.norm(gpm))


@given(seeds)
@PROPS
def test_third_task_never_disturbs_the_first_two(seed: int) -> None:
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    j3 = rng.normal(size=(4, 8))
    e3 = rng.normal(size=4)
    two = control.stack_of_tasks([j1, j2], [-e1, -e2])
    three = control.stack_of_tasks([j1, j2, j3], [-e1, -e2, -e3])
    added = three - two
    # The first level is exact (residual at round-off); the third level's contribution lies
    # in a computed basis of ker [J1; J2], orthogonal to J2's rows to eps·κ(J1)·κ(J2 N).
    smax1, smin1 = sv_range(j1)
    smax2, smin2 = sv_range(j2 @ kernel_basis(j1))
    assert np.linalg.norm(j1 @ three + e1) <= C_DIM * EPS * (
        np.linalg.norm(j1, 2) * np.linalg.norm(three) + np.linalg.norm(e1))
    assert np.linalg.norm(j2 @ added) <= C_DIM * EPS * (smax1 / smin1) * (smax2 / smin2) * (
        np.linalg.norm(j2, 2) * np.linalg.norm(added))
    # The third task uses the free directions: ker J1 ∩ ker J2 has dimension 2 (ker Aᵀ).
    n12 = kernel_basis(np.vstack((j1, j2)))
    assert n12.shape[1] == 2
    assert np.linalg.norm(n12.T @ added) > 0.1 * np.linalg.norm(added)


def test_stack_validation_and_single_level() -> None:
    rng = np.random.default_rng(3)
    j = rng.normal(size=(3, 8))
    e = rng.normal(size=3)
    np.testing.assert_allclose(control.stack_of_tasks([j], [e]), control.truncated_pinv(j) @ e)
    with pytest.raises(ModelError, match="as many"):
        control.stack_of_tasks([j], [e, e])
    with pytest.raises(ModelError, match=r"desired_rates\[0\]"):
        control.stack_of_tasks([j], [np.ones(4)])
    with pytest.raises(ModelError, match=r"jacobians\[1\]"):
        control.stack_of_tasks([j, np.ones((2, 7))], [e, np.ones(2)])
    with pytest.raises(ModelError, match="finite"):
        control.stack_of_tasks([j], [[np.nan, 0, 0]])


# -- saturation ---------------------------------------------------------------------------------


@given(st.lists(st.floats(-10, 10), min_size=1, max_size=8), st.floats(1e-3, 5.0))
@settings(max_examples=100, deadline=None, derandomize=True)
def test_saturate_preserves_direction_and_bounds(values: list[float], bound: float) -> None:
    v = np.array(values)
    out, scale = control.saturate(v, bound)
    assert 0.0 < scale <= 1.0
    assert np.all(np.abs(out) <= bound * (1 + 1e-15))
    np.testing.assert_allclose(out, scale * v, rtol=1e-15)
    if np.abs(v).max() <= bound:
        assert scale == 1.0 and np.array_equal(out, v)
    else:
        assert np.abs(out).max() == pytest.approx(bound, rel=1e-14)


def test_saturate_per_cable_bounds_and_validation() -> None:
    out, scale = control.saturate([1.0, -4.0], [0.5, 1.0])
    np.testing.assert_allclose(out, [0.25, -1.0])
    assert scale == 0.25
    with pytest.raises(ModelError, match="max_abs"):
        control.saturate([1.0], 0.0)
    with pytest.raises(ModelError, match="velocity"):
        control.saturate([np.nan], 1.0)


@given(st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), min_size=1, max_size=8),
       st.floats(0.01, 0.2))
@settings(max_examples=200, deadline=None, derandomize=True)
def test_path_scale_is_the_largest_progress_within_the_bound(pairs: list, bound: float) -> None:
    """s in [0, 1], still + s (moving − still) within the bound, and no larger s is (unless
    s = 1); 0 exactly when the stopped path's command alone exceeds it."""
    still, moving = (np.array(c) for c in zip(*pairs))
    s = control.path_scale(still, moving, bound)
    assert 0.0 <= s <= 1.0
    if np.abs(still).max() >= bound and np.abs(moving).max() > bound:
        assert s == 0.0
        return
    assert np.all(np.abs(still + s * (moving - still)) <= bound * (1 + 1e-12))
    if s < 1.0:
        beyond = still + min(1.0, s + 1e-9) * (moving - still)
        assert np.abs(beyond).max() > bound * (1 - 1e-12)


def test_path_scale_keeps_a_command_within_the_bound_and_validates() -> None:
    assert control.path_scale([0.01, 0.0], [0.05, -0.02], 0.1) == 1.0
    # cable 1 reaches 0.1 at s = 0.5, cable 2 reaches −0.1 at s = 0.75
    assert control.path_scale([0.0, 0.05], [0.2, -0.15], 0.1) == pytest.approx(0.5)
    assert control.path_scale([0.12, 0.0], [0.2, 0.0], 0.1) == 0.0
    with pytest.raises(ModelError, match="shape"):
        control.path_scale([0.0], [0.0, 0.1], 0.1)
    with pytest.raises(ModelError, match="max_abs"):
        control.path_scale([0.0], [0.1], 0.0)
    with pytest.raises(ModelError, match="moving"):
        control.path_scale([0.0], [np.inf], 0.1)


def test_rate_limit() -> None:
    prev = np.array([0.1, -0.1, 0.0])
    new = np.array([0.5, -0.1, 0.2])
    out = control.rate_limit(new, prev, max_accel=1.0, dt=0.1)   # |Δ| ≤ 0.1
    np.testing.assert_allclose(out - prev, (new - prev) * 0.25)
    np.testing.assert_array_equal(control.rate_limit(prev + 0.01, prev, 1.0, 0.1), prev + 0.01)
    with pytest.raises(ModelError, match="shape"):
        control.rate_limit(new, prev[:2], 1.0, 0.1)
    with pytest.raises(ModelError, match="dt"):
        control.rate_limit(new, prev, 1.0, 0.0)
    with pytest.raises(ModelError, match="max_accel"):
        control.rate_limit(new, prev, -1.0, 0.1)


def test_limit_step_returns_the_target_exactly_and_the_scale() -> None:
    from cdprfollow.control.limits import limit_step

    prev = np.array([0.1, -0.2, 0.3])
    target = np.array([0.3, -0.1, 0.25])          # |Δ| ≤ 0.2: within the bound
    out, scale = limit_step(prev, target, 0.2)
    assert scale == 1.0 and out is not target
    np.testing.assert_array_equal(out, target)   # not prev + (target − prev)
    out, scale = limit_step(prev, prev + [0.4, 0.2, 0.0], 0.1)
    assert scale == pytest.approx(0.25)
    np.testing.assert_allclose(out, prev + [0.1, 0.05, 0.0])
    with pytest.raises(ModelError, match="shape"):
        limit_step(prev, target[:2], 0.1)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8),
       st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8), st.floats(1e-3, 1.0))
def test_the_watchdog_shapes_with_the_same_limits(prev: list[float], target: list[float],
                                                   bound: float) -> None:
    """One implementation: the ROS 2 watchdog's rate limit and saturation are limits'."""
    from cdprfollow.control.limits import limit_step
    from cdprfollow.ros2.watchdog import CommandWatchdog, rate_limit as watchdog_rate_limit

    p, t = np.array(prev), np.array(target)
    np.testing.assert_array_equal(watchdog_rate_limit(p, t, bound), limit_step(p, t, bound)[0])
    wd = CommandWatchdog(8, bound, 1.0, 0.1)
    wd.output = p.copy()
    out, _ = wd.step(t, healthy=True)
    np.testing.assert_array_equal(out, limit_step(p, control.saturate(t, bound)[0], 0.1)[0])


# -- regulated_error_for: the main task's rates through another Jacobian ------------------------


def _affine_gpm(j1, j2, e2, lam, ratio):
    return lambda r: control.gpm_velocity(j1, r, j2, e2, lam, ratio)


@given(seeds, st.floats(0.05, 5.0), st.floats(0.05, 20.0), st.floats(0.0, 0.5))
@PROPS
def test_regulated_error_gives_the_rate_through_the_true_jacobian(seed: int, lam: float,
                                                                   ratio: float,
                                                                   change: float) -> None:
    """J l̇(r) = −λ1 e for a J that differs from the law's J1 (rows turned and rescaled, as
    the interaction matrix of a ramp differs from eq. 4's), whatever e2."""
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    j_true = j1 @ (np.eye(8) + change * rng.normal(size=(8, 8)) / np.sqrt(8))
    law = _affine_gpm(j1, j2, e2, lam, ratio)
    try:
        r = control.regulated_error_for(law, j_true, e1, lam)
    except ModelError:  # J M singular: a random J may not reach every error
        return
    out = law(r)
    tol = 1e-7 * (np.linalg.norm(j_true, 2) * np.linalg.norm(out) + lam * np.linalg.norm(e1))
    assert np.linalg.norm(j_true @ out + lam * e1) <= tol


@given(seeds)
@PROPS
def test_regulated_error_is_the_error_when_the_jacobian_is_the_laws(seed: int) -> None:
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    r = control.regulated_error_for(_affine_gpm(j1, j2, e2, 0.7, 1.3), j1, e1, 0.7)
    np.testing.assert_allclose(r, e1, rtol=0, atol=1e-9 * np.abs(e1).max())


def test_regulated_error_refuses_a_jacobian_the_law_cannot_reach() -> None:
    rng = np.random.default_rng(3)
    j1, e1, j2, e2 = random_problem(rng)
    law = _affine_gpm(j1, j2, e2, 1.0, 1.0)
    flat = j1.copy()
    flat[2] = flat[1]                    # two identical rows: one error is out of reach
    with pytest.raises(ModelError, match="singular"):
        control.regulated_error_for(law, flat, e1, 1.0)
    with pytest.raises(ModelError, match="shape"):
        control.regulated_error_for(law, j1[:2], e1, 1.0)
    with pytest.raises(ModelError, match="lambda1"):
        control.regulated_error_for(law, j1, e1, 0.0)


@given(seeds, st.floats(0.05, 3.0))
@PROPS
def test_damped_regulated_error_improves_on_the_prior_and_tends_to_it(seed: int,
                                                                      mu: float) -> None:
    """With damping μ the rate residual through J is never worse than the prior's, the exact
    r is the limit μ → 0 and the prior the limit μ → ∞."""
    rng = np.random.default_rng(seed)
    j1, e1, j2, e2 = random_problem(rng)
    j_true = j1 @ (np.eye(8) + 0.3 * rng.normal(size=(8, 8)) / np.sqrt(8))
    law = _affine_gpm(j1, j2, e2, 1.0, 1.0)
    prior = e1 + rng.normal(size=3) * 0.01
    try:
        exact = control.regulated_error_for(law, j_true, e1, 1.0)
    except ModelError:
        return

    def residual(r):
        return np.linalg.norm(j_true @ law(r) + e1)

    damped = control.regulated_error_for(law, j_true, e1, 1.0, damping=mu, prior=prior)
    assert residual(damped) <= residual(prior) + 1e-12
    tiny = control.regulated_error_for(law, j_true, e1, 1.0, damping=1e-9, prior=prior)
    np.testing.assert_allclose(tiny, exact, atol=1e-9)
    huge = control.regulated_error_for(law, j_true, e1, 1.0, damping=1e9, prior=prior)
    np.testing.assert_allclose(huge, prior, atol=1e-9)


def test_damping_and_prior_are_checked() -> None:
    j1, e1, j2, e2 = random_problem(np.random.default_rng(4))
    law = _affine_gpm(j1, j2, e2, 1.0, 1.0)
    with pytest.raises(ModelError, match="damping"):
        control.regulated_error_for(law, j1, e1, 1.0, damping=-1.0)
    with pytest.raises(ModelError, match="prior"):
        control.regulated_error_for(law, j1, e1, 1.0, damping=0.5, prior=np.zeros(2))
