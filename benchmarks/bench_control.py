"""Cost of one GPM step (eq. 23/24) and of the batched form.

Matrices as on ACROBOT: J1 = L1 A⁺ (3 × 8) with L1 from eq. (4) for a sensor triangle,
J2 = ᵖL2 A⁺ (6 × 8) with ᵖL2 = blockdiag(ʷR_p, L_θu), A a random well-conditioned 8 × 6
(singular values in [1, 3]). J2 P1 is rank 3 of 6 there, as on the robot.

References, measured in the same run on the same matrices:

* the textbook transcription of eq. (20)–(23) with ``numpy.linalg.pinv(M, rcond=1e-6)``:
  J1⁺, the projector P1 = I − J1⁺ J1 from its own pinv call (as a projector helper builds
  it), and (J2 P1)⁺ — three pinv calls plus the products;
* the same with J1⁺ shared between the law and the projector (two pinv calls), reported
  for information;
* for the batch: B single calls of :func:`gpm_velocity` on the same problems.

Timing: ``time.perf_counter_ns`` over many calls per round, the median over rounds, the
measured function and its reference interleaved round by round so that both see the same
machine load.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from cdprfollow import control
from cdprfollow.model import spatial as sp

RCOND = 1e-6
SENSORS_XY = np.array([[0.06, 0.0], [-0.03, 0.052], [-0.03, -0.052]])


def make_problem(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """(J1, e1, J2, e2) of one realistic step."""
    u, _ = np.linalg.qr(rng.normal(size=(8, 8)))
    v, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    a = u[:, :6] @ np.diag(rng.uniform(1.0, 3.0, 6)) @ v.T
    a_pinv = np.linalg.pinv(a)
    x, y = SENSORS_XY.T
    l1 = np.column_stack((np.zeros(3), np.zeros(3), -np.ones(3), -y, x, np.zeros(3)))
    rotation = np.diag([1.0, -1.0, -1.0]) @ sp.so3_exp(rng.normal(size=3) * 0.1)
    l2 = np.zeros((6, 6))
    l2[:3, :3] = rotation
    l2[3:, 3:] = sp.l_theta_u(rng.normal(size=3) * 0.2)
    return (l1 @ a_pinv, rng.normal(size=3) * 0.01, l2 @ a_pinv, rng.normal(size=6) * 0.05)


def textbook_gpm(j1, e1, j2, e2, lambda1, gain_ratio):
    """Eq. (23) written with numpy's pinv: three pinv calls."""
    j1p = np.linalg.pinv(j1, rcond=RCOND)
    p1 = np.eye(j1.shape[1]) - np.linalg.pinv(j1, rcond=RCOND) @ j1
    j2p1p = np.linalg.pinv(j2 @ p1, rcond=RCOND)
    return -lambda1 * (j1p @ e1 + j2p1p @ (gain_ratio * e2 - j2 @ (j1p @ e1)))


def lean_textbook_gpm(j1, e1, j2, e2, lambda1, gain_ratio):
    """Eq. (23) with numpy's pinv, J1⁺ computed once: two pinv calls."""
    j1p = np.linalg.pinv(j1, rcond=RCOND)
    p1 = np.eye(j1.shape[1]) - j1p @ j1
    x1 = j1p @ e1
    return -lambda1 * (x1 + np.linalg.pinv(j2 @ p1, rcond=RCOND) @ (gain_ratio * e2 - j2 @ x1))


def interleaved_medians(funcs: list[Callable[[], object]], calls: list[int],
                        rounds: int = 15) -> list[float]:
    """Median over rounds of the per-call time (µs) of each function, rounds interleaved."""
    for f in funcs:
        for _ in range(20):
            f()
    samples: list[list[float]] = [[] for _ in funcs]
    for _ in range(rounds):
        for i, (f, n) in enumerate(zip(funcs, calls)):
            t0 = time.perf_counter_ns()
            for _ in range(n):
                f()
            samples[i].append((time.perf_counter_ns() - t0) / n / 1e3)
    return [float(np.median(s)) for s in samples]


def run() -> list[dict]:
    rng = np.random.default_rng(20230529)
    j1, e1, j2, e2 = make_problem(rng)
    lam, ratio = 0.88, 1.0

    fast = control.gpm_velocity(j1, e1, j2, e2, lam, ratio)
    ref = textbook_gpm(j1, e1, j2, e2, lam, ratio)
    if not np.allclose(fast, ref, rtol=1e-9, atol=1e-12):
        raise AssertionError("gpm_velocity and the textbook reference disagree")

    t_fast, t_ref, t_lean = interleaved_medians(
        [lambda: control.gpm_velocity(j1, e1, j2, e2, lam, ratio),
         lambda: textbook_gpm(j1, e1, j2, e2, lam, ratio),
         lambda: lean_textbook_gpm(j1, e1, j2, e2, lam, ratio)],
        [2000, 500, 500])
    rows = [
        {"name": "gpm_velocity, one step (J1 3×8, J2 6×8)", "median_us": t_fast,
         "ref_median_us": t_ref, "ratio": t_ref / t_fast,
         "target": "≥ 4× vs 3×pinv textbook", "pass": t_ref / t_fast >= 4.0},
        {"name": "gpm_velocity, one step: absolute", "median_us": t_fast,
         "ref_median_us": None, "ratio": None, "target": "< 25 µs", "pass": t_fast < 25.0},
        {"name": "gpm_velocity vs lean textbook (2×pinv)", "median_us": t_fast,
         "ref_median_us": t_lean, "ratio": t_lean / t_fast, "target": "", "pass": None},
    ]

    b = 1000
    problems = [make_problem(rng) for _ in range(b)]
    bj1, be1, bj2, be2 = (np.stack(x) for x in zip(*problems))
    out = control.gpm_velocity_batch(bj1, be1, bj2, be2, lam, ratio)
    single = np.stack([control.gpm_velocity(*p, lam, ratio) for p in problems])
    scale = np.linalg.norm(single, axis=1, keepdims=True)
    if not np.all(np.abs(out - single) <= 1e-9 * scale):
        raise AssertionError("gpm_velocity_batch and gpm_velocity disagree")

    def singles() -> None:
        for p in problems:
            control.gpm_velocity(*p, lam, ratio)

    t_batch, t_singles = interleaved_medians(
        [lambda: control.gpm_velocity_batch(bj1, be1, bj2, be2, lam, ratio), singles],
        [3, 1], rounds=9)
    per_batch, per_single = t_batch / b, t_singles / b
    rows.append({"name": f"gpm_velocity_batch, B={b}, per problem", "median_us": per_batch,
                 "ref_median_us": per_single, "ratio": per_single / per_batch,
                 "target": "≥ 20× vs single calls", "pass": per_single / per_batch >= 20.0})
    return rows


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from run import format_table

    print(format_table(run()))
