"""Per-node CasADi functions of the hybrid walking model (paper Sec. II), built on the twin.

The optimizer's generalized coordinates are q (22,) = (pelvis x, y, z [m], ZYX Euler
roll, pitch, yaw [rad], 16 leg joints [rad]) — a minimal chart of MuJoCo's qpos
(quaternion) away from pitch = +-90 deg. Velocities v (22,) and accelerations a (22,)
are MuJoCo's qvel/qacc (world linear, body angular, joint rates), so q, v, a map
one-to-one onto the simulator's state.

Functions (SX inside, called on MX decision variables):
    qpos(q) (23,)                  MuJoCo qpos of q
    qdot(q, v) (22,)               dq/dt (Euler-angle rates from the body angular velocity)
    dyn_<s>(q, v, a, u, lam) (22,) D a + H - B u - J_<s>^T lam for the domain with stance s:
                                   lam (9,) = [stance sole x, y, z, pitch, yaw (5); achilles L, R (2);
                                   swing shin, heel spring (2)]
    hol_<s>(q) (9,)                the holonomic constraints of that domain, eta(q)
    holv_<s>(q, v) (9,)            J v
    hola_<s>(q, v, a) (9,)         J a + Jdot v
    y_<s>(q) (9,), dy_<s>(q, v)    outputs and their time derivative (Jy v)
    sole_<side>(q) (5,), solev_<side>(q, v) (3,)   sole pose (x, y, z, pitch, yaw) and linear velocity
    toe_heel_z_<side>(q) (2,)      heights of toe and heel
    impact_<s>(q, v_minus, v_plus, Lam) (22 + 9,)  plastic impact (eq. 8) onto the domain with stance s:
                                   D (v+ - v-) - J_<s>^T Lam = 0 and J_<s> v+ = 0
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ..model import spec
from ..model.twin import Twin, _yaw_pitch
from ..model.tree import CasadiOps as O
from ..model.tree import passive_force, rnea


def euler_to_quat(r, p, y):
    """(w, x, y, z) of R = Rz(y) Ry(p) Rx(r)."""
    cr, sr = ca.cos(r / 2), ca.sin(r / 2)
    cp, sp = ca.cos(p / 2), ca.sin(p / 2)
    cy, sy = ca.cos(y / 2), ca.sin(y / 2)
    return ca.vertcat(cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                      cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quat_to_euler_np(quat: np.ndarray) -> np.ndarray:
    """ZYX (roll, pitch, yaw) of a (w, x, y, z) quaternion (NumPy)."""
    w, x, y, z = quat
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def q_from_qpos(qpos: np.ndarray) -> np.ndarray:
    return np.concatenate([qpos[:3], quat_to_euler_np(qpos[3:7]), qpos[7:]])


class WalkingModel:
    """The per-node functions for one twin (cached)."""

    def __init__(self, twin: Twin):
        self.twin = twin
        self.tree = twin.tree
        self.q = ca.SX.sym("q", 22)
        self.v = ca.SX.sym("v", 22)
        self.a = ca.SX.sym("a", 22)
        self.u = ca.SX.sym("u", 10)
        self.lam = ca.SX.sym("lam", 9)
        self.qpos_expr = ca.vertcat(self.q[:3], euler_to_quat(self.q[3], self.q[4], self.q[5]), self.q[6:])
        self.fqpos = ca.Function("qpos", [self.q], [self.qpos_expr])

    def _sub(self, f: ca.Function, *args):
        """Call a twin Function of (qpos[, qvel]) with this chart."""
        return f(self.qpos_expr, *args)

    @functools.cached_property
    def qdot(self) -> ca.Function:
        r, p = self.q[3], self.q[4]
        w = self.v[3:6]
        ydot = (ca.sin(r) * w[1] + ca.cos(r) * w[2]) / ca.cos(p)
        pdot = ca.cos(r) * w[1] - ca.sin(r) * w[2]
        rdot = w[0] + ca.sin(p) * ydot
        return ca.Function("qdot", [self.q, self.v], [ca.vertcat(self.v[:3], rdot, pdot, ydot, self.v[6:])])

    def _constraint_parts(self, stance: str):
        swing = spec.other(stance)
        parts = [self.twin.constraint(f"stance_{stance}"), self.twin.constraint("achilles"), self.twin.constraint(f"springs_{swing}")]
        eta = ca.vertcat(*[self._sub(p[0]) for p in parts])
        J = ca.vertcat(*[self._sub(p[1]) for p in parts])
        Jd = ca.vertcat(*[self._sub(p[2], self.v) for p in parts])
        return eta, J, Jd

    @functools.lru_cache(maxsize=None)
    def dyn(self, stance: str) -> ca.Function:
        _, J, _ = self._constraint_parts(stance)
        tree = self.tree
        qp = self.qpos_expr
        # D a + H with H = Coriolis + gravity - passive (springs, damping)
        lhs = rnea(tree, O, qp, self.v, self.a, gravity=True) + ca.DM(tree.armature) * self.a \
            - passive_force(tree, O, qp, self.v)
        res = lhs - ca.DM(tree.B()) @ self.u - J.T @ self.lam
        return ca.Function(f"dyn_{stance}", [self.q, self.v, self.a, self.u, self.lam], [res])

    @functools.lru_cache(maxsize=None)
    def hol(self, stance: str) -> tuple[ca.Function, ca.Function, ca.Function]:
        eta, J, Jd = self._constraint_parts(stance)
        return (ca.Function(f"hol_{stance}", [self.q], [eta]),
                ca.Function(f"holv_{stance}", [self.q, self.v], [J @ self.v]),
                ca.Function(f"hola_{stance}", [self.q, self.v, self.a], [J @ self.a + Jd]))

    @functools.lru_cache(maxsize=None)
    def outputs(self, stance: str) -> tuple[ca.Function, ca.Function]:
        y, Jy = self.twin.y(stance)
        return (ca.Function(f"y_{stance}", [self.q], [self._sub(y)]),
                ca.Function(f"dy_{stance}", [self.q, self.v], [self._sub(Jy) @ self.v]))

    @functools.lru_cache(maxsize=None)
    def sole(self, side: str) -> tuple[ca.Function, ca.Function]:
        p, R = self.twin.site_expr(f"{side}_sole")
        pitch, yaw = _yaw_pitch(R)
        pose = ca.substitute(ca.vertcat(p, pitch, yaw), self.twin.q, self.qpos_expr)
        J = self._sub(self.twin.jac(f"{side}_sole"))
        return (ca.Function(f"sole_{side}", [self.q], [pose]), ca.Function(f"solev_{side}", [self.q, self.v], [J @ self.v]))

    @functools.lru_cache(maxsize=None)
    def toe_heel_z(self, side: str) -> ca.Function:
        z = [self._sub(self.twin.pos(f"{side}_{k}"))[2] for k in ("toe", "heel")]
        return ca.Function(f"toe_heel_z_{side}", [self.q], [ca.vertcat(*z)])

    @functools.lru_cache(maxsize=None)
    def impact(self, stance: str) -> ca.Function:
        """Plastic impact onto the domain with stance `stance` (its constraints become active)."""
        vp = ca.SX.sym("vp", 22)
        Lam = ca.SX.sym("Lam", 9)
        _, J, _ = self._constraint_parts(stance)
        Dm = self._sub(self.twin.D)
        res = ca.vertcat(Dm @ (vp - self.v) - J.T @ Lam, J @ vp)
        return ca.Function(f"impact_{stance}", [self.q, self.v, vp, Lam], [res])
