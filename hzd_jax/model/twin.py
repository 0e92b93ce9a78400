"""The CasADi twin of the MJCF: symbolic dynamics, constraints and outputs (offline only).

Built from the compiled MuJoCo model through `tree.Tree` (the same numbers the
simulator uses). Every function is a `casadi.Function` of (qpos (23,), qvel (22,)):

    D(q) (22, 22)             inertia incl. reflected rotor inertia (= mj_fullM)
    H(q, qd) (22,)            Coriolis + gravity - springs/damping (= qfrc_bias - qfrc_passive)
    B (22, 10)                actuation matrix, gear ratios as entries
    eta_<c>(q), J_<c>(q), Jdot_qd_<c>(q, qd)  for the holonomic constraints c:
        stance_<side> (5,): sole position x, y, z [m], sole pitch, yaw [rad] (paper eq. 3)
        achilles (2,): rod length - 0.5012 [m], left and right (paper eq. 5)
        springs_<side> (2,): shin and heel-spring angles [rad] (paper eq. 6)
    J is d eta/d qpos times G(q) (so it acts on qvel); Jdot_qd = d(J qd)/dq G qd.
    pos_<site>(q) (3,)        world position of every site the outputs and constraints use
    y_<side>(q) (9,), Jy_<side>(q) (9, 22)  outputs for stance side (outputs.py)

Imports casadi: keep it off the online (JAX) path.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from . import spec
from .outputs import Outputs, euler_roll_pitch
from .tree import CasadiOps as O
from .tree import Tree, bias_force, forward_kinematics, qpos_rate_map, rnea, site_pose


def _yaw_pitch(R):
    yaw = ca.atan2(R[1, 0], R[0, 0])
    pitch = ca.atan2(-R[2, 0], ca.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2))
    return pitch, yaw


class Twin:
    """Symbolic model. Construct once per tree; functions are built lazily and cached."""

    def __init__(self, tree: Tree):
        self.tree = tree
        self.q = ca.SX.sym("q", tree.nq)
        self.v = ca.SX.sym("v", tree.nv)
        self.G = qpos_rate_map(O, self.q, tree.nv)
        self.fk = forward_kinematics(tree, O, self.q)
        self.outputs = Outputs(tree)

    # ---------------- dynamics ----------------
    @functools.cached_property
    def D(self) -> ca.Function:
        a = ca.SX.sym("a", self.tree.nv)
        tau = rnea(self.tree, O, self.q, ca.DM.zeros(self.tree.nv), a, gravity=False)
        Dm = ca.jacobian(tau, a) + ca.diag(self.tree.armature)
        return ca.Function("D", [self.q], [ca.densify(Dm)], ["q"], ["D"])

    @functools.cached_property
    def H(self) -> ca.Function:
        return ca.Function("H", [self.q, self.v], [bias_force(self.tree, O, self.q, self.v)], ["q", "v"], ["H"])

    @functools.cached_property
    def B(self) -> np.ndarray:
        return self.tree.B()

    # ---------------- kinematics ----------------
    def site_expr(self, name: str):
        return site_pose(self.tree, O, self.fk, name)

    @functools.lru_cache(maxsize=None)
    def pos(self, name: str) -> ca.Function:
        p, _ = self.site_expr(name)
        return ca.Function(f"pos_{name}", [self.q], [p], ["q"], ["p"])

    @functools.lru_cache(maxsize=None)
    def jac(self, name: str) -> ca.Function:
        """Translational Jacobian (3, nv) of a site w.r.t. qvel (compare with mj_jacSite)."""
        p, _ = self.site_expr(name)
        return ca.Function(f"jac_{name}", [self.q], [ca.jacobian(p, self.q) @ self.G], ["q"], ["J"])

    # ---------------- constraints ----------------
    def eta_expr(self, which: str):
        if which.startswith("stance_"):
            side = which.split("_", 1)[1]
            p, R = self.site_expr(f"{side}_sole")
            pitch, yaw = _yaw_pitch(R)
            return ca.vertcat(p, pitch, yaw)
        if which == "achilles":
            out = []
            for side in spec.SIDES:
                e = self.site_expr(f"{side}_thigh_connector")[0] - self.site_expr(f"{side}_heel_spring_end")[0]
                out.append(ca.sqrt(ca.dot(e, e)) - spec.ACHILLES_LENGTH)
            return ca.vertcat(*out)
        if which.startswith("springs_"):
            side = which.split("_", 1)[1]
            return ca.vertcat(*[self.q[i] for i in spec.SPRING_QPOS[side]])
        raise KeyError(f"unknown constraint {which!r}")

    @functools.lru_cache(maxsize=None)
    def constraint(self, which: str) -> tuple[ca.Function, ca.Function, ca.Function]:
        """(eta(q), J(q), Jdot_qd(q, qd)) of a holonomic constraint set."""
        eta = self.eta_expr(which)
        J = ca.jacobian(eta, self.q) @ self.G
        Jv = J @ self.v
        Jdot_v = ca.jacobian(Jv, self.q) @ (self.G @ self.v)
        return (
            ca.Function(f"eta_{which}", [self.q], [eta], ["q"], ["eta"]),
            ca.Function(f"J_{which}", [self.q], [ca.densify(J)], ["q"], ["J"]),
            ca.Function(f"Jdot_qd_{which}", [self.q, self.v], [Jdot_v], ["q", "v"], ["Jdot_qd"]),
        )

    # ---------------- outputs ----------------
    @functools.lru_cache(maxsize=None)
    def y(self, stance: str) -> tuple[ca.Function, ca.Function]:
        """(y^a(q) (9,), dy/dq G (9, nv)) for stance side."""
        y = self.outputs.actual(O, self.q, stance)
        Jy = ca.jacobian(y, self.q) @ self.G
        return (
            ca.Function(f"y_{stance}", [self.q], [y], ["q"], ["y"]),
            ca.Function(f"Jy_{stance}", [self.q], [ca.densify(Jy)], ["q"], ["Jy"]),
        )


def twin_from_mjmodel(m) -> Twin:
    from .tree import tree_from_mjmodel

    return Twin(tree_from_mjmodel(m))


__all__ = ["Twin", "twin_from_mjmodel", "euler_roll_pitch"]
