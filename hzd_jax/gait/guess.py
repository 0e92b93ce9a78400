"""Initial guesses: a nearly feasible walking motion built by inverse kinematics.

Per node: the stance sole at the origin (flat, zero yaw), rods closed, springs at rest,
the pelvis level at STAND height moving at (vx, vy) over the stance foot, the swing sole
flat on a smooth arc from -L to +L (L = vx T) lifted to 0.16 m at mid-step. Velocities
and accelerations by finite differences; torques and forces by least squares on the
dynamics; alpha by a Bézier fit of the outputs; the impact by its linear system.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import least_squares

from ..gaitlib import bezier
from ..model import spec
from .model import WalkingModel, q_from_qpos
from .problem import reset_indices

PELVIS_HEIGHT = 0.93
STEP_WIDTH = 0.25
LIFT = 0.16
PELVIS_SWAY = 0.06  # pelvis offset towards the stance foot [m]


def _smooth(s):
    return 0.5 - 0.5 * np.cos(np.pi * s)


def ik_domain(wm: WalkingModel, m, stance: str, vx: float, vy: float, N: int, T: float, q_seed: np.ndarray) -> np.ndarray:
    """q (22, N) of one domain by inverse kinematics."""
    sw = spec.other(stance)
    side = 1.0 if stance == "left" else -1.0  # the swing foot is at -side * width
    sole_st, _ = wm.sole(stance)
    sole_sw, _ = wm.sole(sw)
    hol, _, _ = wm.hol(stance)
    tau = np.linspace(0, 1, N)
    L, Ly = vx * T, vy * T
    # the two impacts' widths differ by 2 |vy| T (see problem.py): keep the narrow one >= 0.16 m
    width = max(STEP_WIDTH, 0.16 + abs(Ly))
    out = np.zeros((22, N))
    q = q_seed.copy()
    spring_idx = [spec.qvel_index(s, j) for s in spec.SIDES for j in spec.SPRING_JOINTS]
    for k, t in enumerate(tau):
        px = -L / 2 + L * t
        py = -side * (width / 2 - PELVIS_SWAY) - Ly / 2 + Ly * t
        sx = -L + 2 * L * _smooth(t)
        sy = -side * width + (-Ly + 2 * Ly * _smooth(t))
        sz = LIFT * np.sin(np.pi * t)

        def res(x):
            r = [np.asarray(sole_st(x)).ravel() * 10,
                 np.asarray(hol(x)).ravel()[5:] * 10,
                 (x[:6] - [px, py, PELVIS_HEIGHT, 0, 0, 0]) * 3,
                 (np.asarray(sole_sw(x)).ravel() - [sx, sy, sz, 0, 0]) * 3,
                 x[spring_idx] * 1.0]
            return np.concatenate(r)

        lo = np.r_[[-np.inf] * 6, m.jnt_range[1:, 0]]
        hi = np.r_[[np.inf] * 6, m.jnt_range[1:, 1]]
        q = least_squares(res, np.clip(q, lo + 1e-6, hi - 1e-6), bounds=(lo, hi), xtol=1e-12, ftol=1e-12).x
        out[:, k] = q
    return out


def finite_differences(wm: WalkingModel, m, Q: np.ndarray, h: float):
    """MuJoCo qvel and qacc (22, N) along q (22, N) by central differences."""
    N = Q.shape[1]
    qpos = np.stack([np.asarray(wm.fqpos(Q[:, k])).ravel() for k in range(N)], 1)
    V = np.zeros((22, N))
    for k in range(N):
        a, b = max(k - 1, 0), min(k + 1, N - 1)
        dv = np.zeros(22)
        mujoco.mj_differentiatePos(m, dv, (b - a) * h, qpos[:, a], qpos[:, b])
        V[:, k] = dv
    A = np.gradient(V, h, axis=1)
    return V, A


def initial_guess(wm: WalkingModel, m, domains, vx: float, vy: float, N: int, T: float) -> dict:
    """Per domain d: dict(q, v, a, u, lam, alpha, vplus, Lam) arrays for the NLP."""
    q_seed = q_from_qpos(m.key("stand").qpos)
    h = T / (N - 1)
    tau = np.linspace(0, 1, N)
    out = {}
    for d, st in enumerate(domains):
        Q = ik_domain(wm, m, st, vx, vy, N, T, q_seed)
        V, A = finite_differences(wm, m, Q, h)
        dyn = wm.dyn(st)
        U = np.zeros((10, N))
        Lm = np.zeros((9, N))
        for k in range(N):
            # residual is linear in (u, lam): r = r0 - B u - J^T lam
            r0 = np.asarray(dyn(Q[:, k], V[:, k], A[:, k], np.zeros(10), np.zeros(9))).ravel()
            cols = [np.asarray(dyn(Q[:, k], V[:, k], A[:, k], np.eye(10)[i], np.zeros(9))).ravel() - r0 for i in range(10)]
            cols += [np.asarray(dyn(Q[:, k], V[:, k], A[:, k], np.zeros(10), np.eye(9)[i])).ravel() - r0 for i in range(9)]
            M = np.stack(cols, 1)
            sol, *_ = np.linalg.lstsq(M, -r0, rcond=None)
            U[:, k], Lm[:, k] = sol[:10], sol[10:] / 100.0
        y, _ = wm.outputs(st)
        Y = np.stack([np.asarray(y(Q[:, k])).ravel() for k in range(N)], 1)
        alpha, _ = bezier.fit(tau, Y)
        alpha[8] = 0.0
        imp = wm.impact(spec.other(st))
        r0 = np.asarray(imp(Q[:, -1], V[:, -1], np.zeros(22), np.zeros(9))).ravel()
        cols = [np.asarray(imp(Q[:, -1], V[:, -1], np.eye(22)[i], np.zeros(9))).ravel() - r0 for i in range(22)]
        cols += [np.asarray(imp(Q[:, -1], V[:, -1], np.zeros(22), np.eye(9)[i])).ravel() - r0 for i in range(9)]
        sol, *_ = np.linalg.lstsq(np.stack(cols, 1), -r0, rcond=None)
        land = np.asarray(wm.sole(spec.other(st))[0](Q[:, -1])).ravel()
        qpost = Q[:, -1].copy()
        qpost[:2] -= land[:2]
        qpost[list(reset_indices(st)[:2])] = 0.0
        out[d] = dict(q=Q, v=V, a=A, u=np.clip(U, -m.actuator_ctrlrange[:, 1:], m.actuator_ctrlrange[:, 1:]),
                      lam=Lm, alpha=alpha, vplus=sol[:22], Lam=sol[22:], qpost=qpost)
    return out
