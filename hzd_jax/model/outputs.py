"""The nine outputs y^a(q) of the paper's Sec. III-A, for any back-end (NumPy, JAX, CasADi).

Order (the order of the paper's gain vectors, CASSIE_FACTS.md):
    0 pelvis roll [rad], 1 pelvis pitch [rad], 2 stance hip yaw [rad],
    3 stance leg length [m], 4 swing leg length [m], 5 swing leg pitch [rad],
    6 swing hip roll [rad], 7 swing hip yaw [rad], 8 swing foot pitch [rad].

Leg length and pitch are those of the *undeflected* leg (paper: "controlling the
undeflected leg length and angle of the legs by zeroing the spring deflections"):
the vector psi = p_hip_pitch - p_foot_pitch in the pelvis frame, computed with
hip roll = hip yaw = 0, shin = heel spring = 0, the actual hip pitch and knee,
and the tarsus angle that closes the achilles rod (0.5012 m) on that undeflected
leg, solved exactly by Newton's method (the authors approximate it by
13 deg - knee; CASSIE_FACTS.md allows the exact definition if optimizer and
controller share it, which they do: this module is used by both).
Leg length = |psi|, leg pitch = atan2(psi_x, psi_z) (paper eq. 10).
Pelvis roll/pitch are ZYX Euler angles of the pelvis in the world; swing foot
pitch is the ZYX pitch of the swing sole frame in the world.
"""

from __future__ import annotations

import numpy as np

from . import spec
from .tree import Tree, axis_angle_mat, cross, quat_to_mat

#: Newton iterations of the undeflected-tarsus solve (quadratic convergence from
#: the 13-degree guess: residual < 1e-12 m after 4 on the joint range).
TARSUS_NEWTON_ITERS = 5
TARSUS_GUESS = 0.2269  # [rad] knee + tarsus ~ 13 deg on the undeflected leg (CASSIE_FACTS.md)


def _body(tree: Tree, name_qadr: int) -> int:
    return int(np.nonzero(tree.qadr == name_qadr)[0][0])


class LegIndex:
    """Body and qpos indices of one leg, resolved once from the tree."""

    def __init__(self, tree: Tree, side: str):
        self.side = side
        self.q = {j: spec.qpos_index(side, j) for j in spec.LEG_JOINTS}
        self.body = {j: _body(tree, self.q[j]) for j in spec.LEG_JOINTS}
        self.thigh_site = tree.sites[f"{side}_thigh_connector"]
        self.heel_site = tree.sites[f"{side}_heel_spring_end"]


def _chain_pose(tree: Tree, ops, leg: LegIndex, upto: str, angles: dict, start: str | None = None):
    """Pose (R, p) of body `upto` in the frame of body `start` of the same leg (None: the pelvis)."""
    stop = tree.parent[leg.body["hip_roll"]] if start is None else leg.body[start]
    path = []  # from start (exclusive) to upto, following parents
    b = leg.body[upto]
    while b != stop:
        path.append(b)
        b = tree.parent[b]
    R = ops.const(np.eye(3))
    p = ops.const(np.zeros(3))
    inv = {v: k for k, v in leg.body.items()}
    for b in reversed(path):
        Rrel = ops.const(tree.rot[b]) @ axis_angle_mat(ops, tree.axis[b], angles[inv[b]])
        p = p + R @ ops.const(tree.pos[b])
        R = R @ Rrel
    return R, p


def undeflected_tarsus(tree: Tree, ops, leg: LegIndex, knee):
    """Tarsus angle closing the achilles rod with shin = heel spring = 0 (Newton)."""
    hb = leg.thigh_site[1]
    t = TARSUS_GUESS - knee
    zero = 0.0 * knee
    for _ in range(TARSUS_NEWTON_ITERS):
        ang = {"knee": knee, "shin": zero, "tarsus": t, "heel_spring": zero}
        Rt, pt = _chain_pose(tree, ops, leg, "tarsus", ang, "hip_pitch")
        Rh, ph = _chain_pose(tree, ops, leg, "heel_spring", ang, "hip_pitch")
        p1 = ops.const(hb)
        p2 = ph + Rh @ ops.const(leg.heel_site[1])
        e = p2 - p1
        dist = ops.sqrt(ops.dot(e, e))
        a_w = Rt @ ops.const(tree.axis[leg.body["tarsus"]])
        ddist = ops.dot(e, cross(ops, a_w, p2 - pt)) / dist
        t = t - (dist - spec.ACHILLES_LENGTH) / ddist
    return t


def leg_vector(tree: Tree, ops, qpos, leg: LegIndex):
    """psi = p_hip_pitch - p_foot_pitch of the undeflected leg, in the pelvis frame (3,)."""
    knee = qpos[leg.q["knee"]]
    zero = 0.0 * knee
    t = undeflected_tarsus(tree, ops, leg, knee)
    ang = {"hip_roll": zero, "hip_yaw": zero, "hip_pitch": qpos[leg.q["hip_pitch"]], "knee": knee,
           "shin": zero, "tarsus": t, "heel_spring": zero, "foot": zero}
    R_hp, p_hp = _chain_pose(tree, ops, leg, "hip_pitch", ang)
    R_fp, p_fp = _chain_pose(tree, ops, leg, "foot", ang)
    return p_hp - p_fp


def euler_roll_pitch(ops, R):
    """ZYX Euler roll and pitch of a rotation matrix."""
    roll = ops.arctan2(R[2, 1], R[2, 2])
    pitch = ops.arctan2(-R[2, 0], ops.sqrt(R[2, 1] * R[2, 1] + R[2, 2] * R[2, 2]))
    return roll, pitch


class Outputs:
    """y^a(q) for a stance side, for one tree (indices resolved at construction)."""

    def __init__(self, tree: Tree):
        self.tree = tree
        self.legs = {s: LegIndex(tree, s) for s in spec.SIDES}

    def actual(self, ops, qpos, stance: str):
        """y^a(q) (9,) for stance leg `stance` ('left' or 'right')."""
        tree = self.tree
        st, sw = self.legs[stance], self.legs[spec.other(stance)]
        Rp = quat_to_mat(ops, [qpos[3], qpos[4], qpos[5], qpos[6]])
        roll, pitch = euler_roll_pitch(ops, Rp)
        psi_st = leg_vector(tree, ops, qpos, st)
        psi_sw = leg_vector(tree, ops, qpos, sw)
        # swing sole orientation in the world
        Rsole = self._sole_rotation(ops, qpos, Rp, sw)
        _, foot_pitch = euler_roll_pitch(ops, Rsole)
        return ops.concat([
            roll,
            pitch,
            qpos[st.q["hip_yaw"]],
            ops.sqrt(ops.dot(psi_st, psi_st)),
            ops.sqrt(ops.dot(psi_sw, psi_sw)),
            ops.arctan2(psi_sw[0], psi_sw[2]),
            qpos[sw.q["hip_roll"]],
            qpos[sw.q["hip_yaw"]],
            foot_pitch,
        ])

    def _sole_rotation(self, ops, qpos, Rp, leg: LegIndex):
        ang = {j: qpos[leg.q[j]] for j in spec.LEG_JOINTS}
        R, _ = _chain_pose(self.tree, ops, leg, "foot", ang)
        _, _, srot = self.tree.sites[f"{leg.side}_sole"]
        return Rp @ R @ ops.const(srot)
