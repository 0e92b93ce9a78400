"""The step-to-step (Poincaré) return map of the closed loop, linearized by finite differences (NumPy + MuJoCo C).

The section is a fixed phase of the controller's step: SECTION_STEPS (120) control steps after the
controller declares an impact (hzd_jax.lab.certify), when the impact transient is over, the new stance
foot is flat and still on the ground and the old one is in the air (measured: the old foot lifts within
13 ms at (0.5, 0); at 40 ms the new stance foot of (1.0, 0.1) still pitched and yawed at 0.15-0.21 rad/s,
which the chart holds fixed). The multipliers do not depend on the section's phase (measured at 120 and
200: (0.5, 0) 0.739 / 0.737, (1.0, 0.1) 0.77 / 0.82).
A section state is a state of the sampled closed loop *on the control grid*, so a rollout restarted
from it reproduces the run (the restart residual of the certificate):

    z = (qpos (23), qvel (22), v_bar_{k-1} (2), v_mean (2), v_int (2))

(the robot and the controller's memory at that phase: the previous step's average velocity, which
selects the gait, the mean of the current step's velocity samples so far, and the velocity
regulator's integral; the step phase itself is fixed by the section). The map linearized is the
**stride map** P = P_R o P_L: P_L takes a left-stance section state to the next (right-stance) one,
P_R back to the next left-stance one; each one-step Jacobian is computed on its own and the two are
multiplied. The stride map is the return map of every gait (the one-step map with a mirror returns
only for the vy = 0 gaits). Its eigenvalues are the orbit's multipliers per stride (two steps).

The impact that ends a step is declared at the first control step at which the swing foot is low
enough, so the map is piecewise smooth with jumps of one control period. Each one-step Jacobian is
J = J_M + dz'/dM (x) dtau/dz (`timing_jacobian`): J_M with the impact forced at the nominal control
step M (the time fallback set to it, the foot-height guard off), plus the effect of moving the impact
by the guard crossing's continuous time tau (the guard interpolated between the two control steps
around the impact, a smooth function of the state), its gradient from the plain closed loop's
perturbed rollouts, each at its own crossing (in a rollout with the impact forced at M the guard is
read off its crossing, in contact, where it is flat); dz'/dM from two more rollouts with the impact
forced one step earlier and one step later. This is the map the closed loop follows on average,
with a bounded jitter of one control period that the differences never straddle.

Reduced coordinates (a Chart at a section state z*, all in the *aligned* frame of `align`: base x,
y = 0 and pelvis yaw = 0, because the closed loop is invariant to translations and yaw on flat
ground, directions whose multiplier is 1 by symmetry):
  - positions: the tangent directions dq (22, MuJoCo's qvel space) that keep the stance sole's height
    and pitch and both achilles rods' lengths (from MuJoCo C's site and tendon Jacobians), and leave
    base x, y and the pelvis yaw unchanged to first order (so that `align` is the identity on them to
    first order): 22 - 4 - 3 = 15 directions;
  - velocities: the dqd (22) in the null space of the velocity constraints (stance sole x, y, z,
    pitch, yaw and the rods): 22 - 7 = 15 directions;
  - the controller's memory: 6.
36 coordinates, an orthonormal basis E (51 x 36) from SVDs. A perturbed state is z* moved along E
then projected back onto the constraints (Gauss-Newton on the position constraints, minimum-norm
velocity correction), and its coordinates are *measured* (E^T of its difference to z*), so the
Jacobian J = dOut dIn^-1 of central differences does not assume the projection is exact. The
deviation of the perturbed output states outside span(E) is reported as `leak` (root-sum-square over
the images relative to theirs: one image that a strongly contracting direction brings near the orbit is
otherwise all float32 jitter).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..model import spec

N_CTRL = 6  # v_bar_{k-1} (2), v_mean (2), v_int (2)


def _yaw(q):
    w, x, y, z = q[3:7]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def align(q, qd):
    """(qpos, qvel) moved to base x = y = 0 and rotated about the vertical so that the pelvis yaw is 0
    (the base's world linear velocity rotated with it; its body-frame angular velocity and the joints
    unchanged)."""
    import mujoco

    q, qd = np.array(q, float), np.array(qd, float)
    psi = _yaw(q)
    rz = np.array([np.cos(-psi / 2), 0.0, 0.0, np.sin(-psi / 2)])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, rz, q[3:7])
    q[0:2] = 0.0
    q[3:7] = quat / np.linalg.norm(quat)
    c, s = np.cos(-psi), np.sin(-psi)
    qd[0:2] = [c * qd[0] - s * qd[1], s * qd[0] + c * qd[1]]
    return q, qd


def _constraints(m, d, side: str):
    """(phi_pos (4,), J_pos (4, nv), J_vel (7, nv)) at d's qpos, on a `side`-stance step: the stance
    sole's z and ZYX pitch and the two achilles lengths for positions; the stance sole's x, y, z, pitch,
    yaw and the rods for velocities (the swing foot is free)."""
    import mujoco

    from ..gait.check import _sole_jacobian
    from ..model.mjutil import tendon_jacobian

    mujoco.mj_fwdPosition(m, d)
    sid = m.site(f"{side}_sole").id
    R = d.site_xmat[sid].reshape(3, 3)
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    tids = [m.tendon(f"{s}_achilles").id for s in spec.SIDES]
    Js = _sole_jacobian(m, d, side)
    Jt = tendon_jacobian(m, d)[tids]
    phi = np.r_[d.site_xpos[sid, 2], pitch, d.ten_length[tids]]
    return phi, np.vstack([Js[[2, 3]], Jt]), np.vstack([Js, Jt])


def _null(A, tol=1e-9):
    _, s, vt = np.linalg.svd(A)
    rank = int(np.sum(s > tol * max(s[0], 1.0)))
    return vt[rank:].T


@dataclasses.dataclass
class Chart:
    """Reduced coordinates at a section state (aligned): q (23,), qd (22,), c (6,) = (v_bar, v_mean, v_int);
    side: the stance leg ('left'/'right'); E (51, n) orthonormal basis (columns: positions, then
    velocities, then the controller's 6)."""

    m: object
    side: str
    q: np.ndarray
    qd: np.ndarray
    c: np.ndarray
    E: np.ndarray
    n_pos: int
    n_vel: int

    @classmethod
    def at(cls, m, side: str, q, qd, c) -> "Chart":
        import mujoco

        q, qd = align(q, qd)
        d = mujoco.MjData(m)
        d.qpos[:] = q
        _, Jp, Jv = _constraints(m, d, side)
        nv = m.nv
        cyc = np.zeros((3, nv))  # the gradients of base x, y and pelvis yaw (what `align` sets to 0)
        cyc[0, 0] = cyc[1, 1] = 1.0
        h = 1e-7
        for k in range(3, 6):
            qq, e = q.copy(), np.zeros(nv)
            e[k] = h
            mujoco.mj_integratePos(m, qq, e, 1.0)
            cyc[2, k] = (_yaw(qq) - _yaw(q)) / h
        Nq, Nv = _null(np.vstack([Jp, cyc])), _null(Jv)
        E = np.zeros((2 * nv + N_CTRL, Nq.shape[1] + Nv.shape[1] + N_CTRL))
        E[:nv, :Nq.shape[1]] = Nq
        E[nv:2 * nv, Nq.shape[1]:Nq.shape[1] + Nv.shape[1]] = Nv
        E[2 * nv:, Nq.shape[1] + Nv.shape[1]:] = np.eye(N_CTRL)
        return cls(m, side, q, qd, np.asarray(c, float), E, Nq.shape[1], Nv.shape[1])

    @property
    def dim(self) -> int:
        return self.E.shape[1]

    def delta(self, q, qd, c) -> np.ndarray:
        """(51,) difference of state (q, qd, c) (aligned here) to the chart's state."""
        import mujoco

        q, qd = align(q, qd)
        dq = np.zeros(self.m.nv)
        mujoco.mj_differentiatePos(self.m, dq, 1.0, self.q, q)
        return np.r_[dq, qd - self.qd, np.asarray(c, float) - self.c]

    def split(self, q, qd, c) -> tuple[np.ndarray, float, float]:
        """(reduced coordinates (dim,), size of the part of the difference to the chart's state outside span(E),
        size of the whole difference)."""
        dlt = self.delta(q, qd, c)
        a = self.E.T @ dlt
        return a, float(np.linalg.norm(dlt - self.E @ a)), float(np.linalg.norm(dlt))

    def coords(self, q, qd, c) -> tuple[np.ndarray, float]:
        """(reduced coordinates (dim,), leak: the relative size of the part outside span(E))."""
        a, out, n = self.split(q, qd, c)
        return a, out / n if n > 0 else 0.0

    def point(self, a, project: bool = True):
        """(q, qd, c) of the state at reduced coordinates a (dim,); with project, moved back onto the
        constraints (positions: Gauss-Newton on the position constraints; velocities: the
        minimum-norm change that keeps the velocity constraints' values of the chart state)."""
        import mujoco

        m, nv = self.m, self.m.nv
        dlt = self.E @ np.asarray(a, float)
        q = self.q.copy()
        mujoco.mj_integratePos(m, q, dlt[:nv], 1.0)
        qd = self.qd + dlt[nv:2 * nv]
        c = self.c + dlt[2 * nv:]
        if project:
            d = mujoco.MjData(m)
            d.qpos[:] = self.q
            phi0, _, Jv0 = _constraints(m, d, self.side)
            for _ in range(3):
                d.qpos[:] = q
                phi, Jp, _ = _constraints(m, d, self.side)
                mujoco.mj_integratePos(m, q, -np.linalg.pinv(Jp) @ (phi - phi0), 1.0)
            d.qpos[:] = q
            _, _, Jv = _constraints(m, d, self.side)
            qd = qd - np.linalg.pinv(Jv) @ (Jv @ qd - Jv0 @ self.qd)
        return q, qd, c


def perturbations(chart: Chart, eps, dims: int | None = None):
    """Central-difference pairs along the first `dims` basis directions (default all): list of 2 x dims
    states (q, qd, c), ordered (+e_0, -e_0, +e_1, ...). eps: a scalar or (dim,) step per coordinate."""
    n = chart.dim if dims is None else min(int(dims), chart.dim)
    eps = np.broadcast_to(np.asarray(eps, float), (chart.dim,))
    out = []
    for i in range(n):
        for sgn in (1.0, -1.0):
            a = np.zeros(chart.dim)
            a[i] = sgn * eps[i]
            out.append(chart.point(a))
    return out


def default_eps(chart: Chart, scale: float = 1e-3) -> np.ndarray:
    """Steps per coordinate: `scale` for positions [m, rad] and v_int [m], 5 x scale for velocities [m/s, rad/s],
    v_bar and v_mean [m/s]."""
    e = np.full(chart.dim, scale)
    e[chart.n_pos:chart.n_pos + chart.n_vel + 4] = 5 * scale
    return e


def jacobian(c_in: np.ndarray, c_out: np.ndarray) -> np.ndarray:
    """The Jacobian from central differences: c_in (2n, n_in), c_out (2n, n_out) the measured coordinates
    of the perturbed inputs and of their images, rows paired (+, -). Returns (n_out, n) dOut dIn^-1 with
    dIn restricted to the first n input coordinates (n = n_in for a full set)."""
    dI = (c_in[0::2] - c_in[1::2])  # (n, n_in)
    dO = (c_out[0::2] - c_out[1::2])  # (n, n_out)
    n = dI.shape[0]
    return np.linalg.solve(dI[:, :n], dO).T


def crossing_gradient(c_in: np.ndarray, t: np.ndarray, guard: np.ndarray, c0: np.ndarray, t0: float) -> np.ndarray:
    """Gradient (n,) of the guard crossing time from the perturbed closed loops: c_in (2n, n_in) their inputs'
    coordinates, rows paired (+, -), t (2n,) their crossing times, guard (2n,) whether their impact came from
    the guard; c0 (n_in,), t0: the unperturbed one's (from the guard). A pair with one impact from the time
    fallback gives the one-sided difference of its other one against the unperturbed rollout; a pair with
    both from the fallback gives 0 (there the impact time does not depend on the state)."""
    c_in, t, guard = np.asarray(c_in, float), np.asarray(t, float), np.asarray(guard, bool)
    n = c_in.shape[0] // 2
    dI, dO = np.zeros((n, c_in.shape[1])), np.zeros(n)
    for i in range(n):
        p, m = 2 * i, 2 * i + 1
        if guard[p] and guard[m]:
            dI[i], dO[i] = c_in[p] - c_in[m], t[p] - t[m]
        elif guard[p] or guard[m]:
            k = p if guard[p] else m
            dI[i], dO[i] = c_in[k] - c0, t[k] - t0
        else:
            dI[i] = c_in[p] - c_in[m]
    return np.linalg.solve(dI[:, :n], dO)


def timing_jacobian(J_fixed: np.ndarray, dtau: np.ndarray, z_early: np.ndarray, z_late: np.ndarray) -> np.ndarray:
    """The one-step Jacobian with the impact's timing: J_fixed (n_out, n) with the impact forced at the nominal
    control step M, dtau (n,) the gradient of the guard crossing's continuous time [control steps], z_early /
    z_late (n_out,) the coordinates of the images with the impact forced at M - 1 / M + 1."""
    return J_fixed + np.outer(0.5 * (np.asarray(z_late) - np.asarray(z_early)), dtau)


def stride_spectrum(J_left: np.ndarray, J_right: np.ndarray, k: int = 6) -> dict:
    """Eigenvalues of the stride map J_right @ J_left: spectral_radius, and the k largest in modulus as
    [re, im] pairs."""
    lam = np.linalg.eigvals(J_right @ J_left)
    lam = lam[np.argsort(-np.abs(lam))]
    return {"spectral_radius": float(np.abs(lam[0])), "eigenvalues": [[float(v.real), float(v.imag)] for v in lam[:k]],
            "all": lam}


__all__ = ["Chart", "align", "perturbations", "default_eps", "jacobian", "crossing_gradient", "timing_jacobian", "stride_spectrum", "N_CTRL"]
