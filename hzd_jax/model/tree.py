"""Rigid-body tree of the compiled MJCF, with kinematics and dynamics written once
for three array back-ends: NumPy (float64 checks), JAX (the controller) and
CasADi SX (the gait optimizer).

The numbers come from `mujoco.MjModel` (body frames, inertias, joint axes,
armature, springs), never from a second hand-typed copy. Conventions are
MuJoCo's: qpos (nq,) with the free joint as (position, quaternion w x y z);
qvel (nv,) with the free joint's linear velocity in the world frame and its
angular velocity in the body frame.

Dynamics (paper eq. 1):  D(q) qdd + H(q, qd) = B u + J(q)^T lambda, with
    D = the joint-space inertia incl. reflected rotor inertia (MuJoCo's qM),
    H = Coriolis + gravity - passive (springs and damping) = qfrc_bias - qfrc_passive,
    B = (nv, nu) actuation matrix with the gear ratios as entries.
"""

from __future__ import annotations

import dataclasses

import numpy as np


# --------------------------------------------------------------------------
# Array back-ends
# --------------------------------------------------------------------------
class NumpyOps:
    """Back-end for NumPy (and the template for the others). Vectors are (3,) arrays."""

    import numpy as xp

    sin, cos, sqrt, arctan2 = np.sin, np.cos, np.sqrt, np.arctan2

    @staticmethod
    def const(a):
        return np.asarray(a, dtype=float)

    @staticmethod
    def vec(*c):
        return np.array(c, dtype=np.result_type(*[np.asarray(x) for x in c], float))

    @staticmethod
    def mat(rows):
        return np.array(rows, dtype=float)

    @staticmethod
    def concat(parts):
        return np.concatenate([np.reshape(p, (-1,)) for p in parts])

    @staticmethod
    def T(M):
        return M.T

    @staticmethod
    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


class JaxOps(NumpyOps):
    """JAX back-end (traceable, jittable)."""

    @staticmethod
    def _jnp():
        import jax.numpy as jnp

        return jnp

    @classmethod
    def const(cls, a):
        return cls._jnp().asarray(np.asarray(a))

    @classmethod
    def vec(cls, *c):
        return cls._jnp().stack([cls._jnp().asarray(x) for x in c])

    @classmethod
    def mat(cls, rows):
        jnp = cls._jnp()
        return jnp.stack([jnp.stack([jnp.asarray(x) for x in r]) for r in rows])

    @classmethod
    def concat(cls, parts):
        jnp = cls._jnp()
        return jnp.concatenate([jnp.reshape(jnp.asarray(p), (-1,)) for p in parts])

    sin = staticmethod(lambda x: JaxOps._jnp().sin(x))
    cos = staticmethod(lambda x: JaxOps._jnp().cos(x))
    sqrt = staticmethod(lambda x: JaxOps._jnp().sqrt(x))
    arctan2 = staticmethod(lambda y, x: JaxOps._jnp().arctan2(y, x))


class CasadiOps(NumpyOps):
    """CasADi SX/MX back-end. Vectors are (3, 1) column matrices."""

    @staticmethod
    def _ca():
        import casadi

        return casadi

    @classmethod
    def const(cls, a):
        a = np.asarray(a, dtype=float)
        return cls._ca().DM(a if a.ndim != 1 else a.reshape(-1, 1))

    @classmethod
    def vec(cls, *c):
        return cls._ca().vertcat(*c)

    @classmethod
    def mat(cls, rows):
        ca = cls._ca()
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])

    @classmethod
    def concat(cls, parts):
        return cls._ca().vertcat(*parts)

    sin = staticmethod(lambda x: CasadiOps._ca().sin(x))
    cos = staticmethod(lambda x: CasadiOps._ca().cos(x))
    sqrt = staticmethod(lambda x: CasadiOps._ca().sqrt(x))
    arctan2 = staticmethod(lambda y, x: CasadiOps._ca().atan2(y, x))


def cross(ops, a, b):
    return ops.vec(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def quat_to_mat(ops, q):
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ops.mat(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def axis_angle_mat(ops, axis: np.ndarray, th):
    """Rotation by angle th about a constant unit axis (Rodrigues)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    K2 = K @ K
    s, c = ops.sin(th), ops.cos(th)
    return ops.mat([[float(i == j) + s * K[i, j] + (1 - c) * K2[i, j] for j in range(3)] for i in range(3)])


def qpos_rate_map(ops, qpos, nv: int):
    """G (nq, nv) with dqpos/dt = G(qpos) qvel (free joint quaternion: qdot = 1/2 q * (0, w))."""
    w, x, y, z = qpos[3], qpos[4], qpos[5], qpos[6]
    E = [[-x, -y, -z], [w, -z, y], [z, w, -x], [-y, x, w]]
    nq = nv + 1
    rows = []
    for i in range(nq):
        row = []
        for j in range(nv):
            if i < 3:
                row.append(1.0 if i == j else 0.0)
            elif i < 7:
                row.append(0.5 * E[i - 3][j - 3] if 3 <= j < 6 else 0.0)
            else:
                row.append(1.0 if j == i - 1 else 0.0)
        rows.append(row)
    if ops is CasadiOps:
        ca = ops._ca()
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])
    return ops.mat(rows)


# --------------------------------------------------------------------------
# The tree
# --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Tree:
    """Static description of the kinematic tree (NumPy arrays; never traced).

    parent: (nb,) parent body index (-1 for the world body 0)
    pos: (nb, 3) body origin in the parent frame [m]
    rot: (nb, 3, 3) body orientation in the parent frame (at joint angle 0)
    jtype: (nb,) 'free', 'hinge' or '' (no joint)
    axis: (nb, 3) hinge axis in the body frame
    qadr, vadr: (nb,) qpos / qvel address of the body's joint (-1 if none)
    mass: (nb,) [kg]; com: (nb, 3) centre of mass in the body frame [m]
    inertia: (nb, 3, 3) inertia about the centre of mass in the body frame [kg m^2]
    armature, damping, stiffness: (nv,) per dof [kg m^2], [N m s/rad], [N m/rad]
    springref: (nv,) spring rest angle per dof [rad]
    gravity: (3,) [m/s^2]
    gear: (nu,) actuator gear ratios; act_dof: (nu,) qvel index each actuator drives
    sites: name -> (body, pos (3,), rot (3, 3))
    """

    parent: np.ndarray
    pos: np.ndarray
    rot: np.ndarray
    jtype: tuple
    axis: np.ndarray
    qadr: np.ndarray
    vadr: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    springref: np.ndarray
    gravity: np.ndarray
    gear: np.ndarray
    act_dof: np.ndarray
    sites: dict
    nq: int
    nv: int

    @property
    def nbody(self) -> int:
        return len(self.parent)

    def B(self) -> np.ndarray:
        """(nv, nu) actuation matrix: gear ratio at (actuated dof, actuator)."""
        Bm = np.zeros((self.nv, len(self.gear)))
        Bm[self.act_dof, np.arange(len(self.gear))] = self.gear
        return Bm


def _quat2mat(q) -> np.ndarray:
    return quat_to_mat(NumpyOps, np.asarray(q, dtype=float))


def tree_from_mjmodel(m) -> Tree:
    """Read the tree from a compiled MuJoCo model (one joint per body at its origin)."""
    import mujoco

    nb = m.nbody
    jtype, axis = [], np.zeros((nb, 3))
    qadr, vadr = -np.ones(nb, int), -np.ones(nb, int)
    for b in range(nb):
        n = m.body_jntnum[b]
        if n == 0:
            jtype.append("")
            continue
        if n != 1:
            raise ValueError(f"body {m.body(b).name}: {n} joints; the tree supports one joint per body")
        j = m.body_jntadr[b]
        if np.abs(m.jnt_pos[j]).max() > 0:
            raise ValueError(f"joint {m.joint(j).name}: joint not at its body origin")
        t = m.jnt_type[j]
        if t == mujoco.mjtJoint.mjJNT_FREE:
            jtype.append("free")
        elif t == mujoco.mjtJoint.mjJNT_HINGE:
            jtype.append("hinge")
        else:
            raise ValueError(f"joint {m.joint(j).name}: type {t} not supported")
        axis[b] = m.jnt_axis[j]
        qadr[b], vadr[b] = m.jnt_qposadr[j], m.jnt_dofadr[j]
    inertia = np.zeros((nb, 3, 3))
    for b in range(nb):
        R = _quat2mat(m.body_iquat[b])
        inertia[b] = R @ np.diag(m.body_inertia[b]) @ R.T
    stiffness = np.zeros(m.nv)
    springref = np.zeros(m.nv)
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            stiffness[m.jnt_dofadr[j]] = m.jnt_stiffness[j]
            springref[m.jnt_dofadr[j]] = m.qpos_spring[m.jnt_qposadr[j]]
    if m.nu and np.any(m.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
        raise ValueError("only joint actuators are supported")
    sites = {}
    for s in range(m.nsite):
        sites[m.site(s).name] = (int(m.site_bodyid[s]), m.site_pos[s].copy(), _quat2mat(m.site_quat[s]))
    parent = np.array(m.body_parentid, int)
    parent[0] = -1
    for b in range(nb):
        if jtype[b] == "free" and parent[b] != 0:
            raise ValueError(f"body {m.body(b).name}: a free joint must be on a child of the world")
    return Tree(
        parent=parent,
        pos=m.body_pos.copy(),
        rot=np.stack([_quat2mat(q) for q in m.body_quat]),
        jtype=tuple(jtype),
        axis=axis,
        qadr=qadr,
        vadr=vadr,
        mass=m.body_mass.copy(),
        com=m.body_ipos.copy(),
        inertia=inertia,
        armature=m.dof_armature.copy(),
        damping=m.dof_damping.copy(),
        stiffness=stiffness,
        springref=springref,
        gravity=m.opt.gravity.copy(),
        gear=m.actuator_gear[:, 0].copy(),
        act_dof=np.array([m.jnt_dofadr[m.actuator_trnid[a, 0]] for a in range(m.nu)], int),
        sites=sites,
        nq=m.nq,
        nv=m.nv,
    )


# --------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------
def _mv(ops, M, v):
    """Matrix (3, 3) times vector (3,), for any back-end."""
    return M @ v


def forward_kinematics(tree: Tree, ops, qpos):
    """World rotation (3, 3) and position (3,) of every body frame: (R list, p list)."""
    R = [ops.const(np.eye(3))]
    p = [ops.const(np.zeros(3))]
    for b in range(1, tree.nbody):
        par = tree.parent[b]
        jt = tree.jtype[b]
        if jt == "free":
            a = tree.qadr[b]
            Rb = quat_to_mat(ops, [qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]])
            pb = ops.vec(qpos[a], qpos[a + 1], qpos[a + 2])
        else:
            Rrel = ops.const(tree.rot[b])
            if jt == "hinge":
                Rrel = Rrel @ axis_angle_mat(ops, tree.axis[b], qpos[tree.qadr[b]])
            Rb = R[par] @ Rrel
            pb = p[par] + _mv(ops, R[par], ops.const(tree.pos[b]))
        R.append(Rb)
        p.append(pb)
    return R, p


def site_pose(tree: Tree, ops, fk, name: str):
    """World position (3,) and rotation (3, 3) of a site, given forward_kinematics output."""
    R, p = fk
    b, sp, sr = tree.sites[name]
    return p[b] + _mv(ops, R[b], ops.const(sp)), R[b] @ ops.const(sr)


def _rel_rot(tree: Tree, ops, qpos, b):
    Rrel = ops.const(tree.rot[b])
    if tree.jtype[b] == "hinge":
        Rrel = Rrel @ axis_angle_mat(ops, tree.axis[b], qpos[tree.qadr[b]])
    return Rrel


def _velocities(tree: Tree, ops, qpos, qvel, qacc, gravity: bool):
    """Body-frame (omega, v, alpha, a) of every body by the forward Newton-Euler pass.

    a is the classical acceleration of the body origin; with gravity=True the
    base is accelerated by -g (so forces include gravity).
    """
    z = ops.const(np.zeros(3))
    g = ops.const(tree.gravity if gravity else np.zeros(3))
    # the world body is at rest; gravity enters as an upward acceleration of the world
    om, v, al, ac, Rrels, Rw = [z], [z], [z], [-g], [None], [ops.const(np.eye(3))]
    for b in range(1, tree.nbody):
        par = tree.parent[b]
        jt = tree.jtype[b]
        if jt == "free":
            qa, va = tree.qadr[b], tree.vadr[b]
            Rb = quat_to_mat(ops, [qpos[qa + 3], qpos[qa + 4], qpos[qa + 5], qpos[qa + 6]])
            RbT = ops.T(Rb)
            w = ops.vec(qvel[va + 3], qvel[va + 4], qvel[va + 5])
            vlin = ops.vec(qvel[va], qvel[va + 1], qvel[va + 2])
            alin = ops.vec(qacc[va], qacc[va + 1], qacc[va + 2])
            om.append(w)
            v.append(_mv(ops, RbT, vlin))
            al.append(ops.vec(qacc[va + 3], qacc[va + 4], qacc[va + 5]))
            ac.append(_mv(ops, RbT, alin + ac[par]))
            Rrels.append(Rb)
            Rw.append(Rb)
            continue
        Rrel = _rel_rot(tree, ops, qpos, b)
        RT = ops.T(Rrel)
        r = ops.const(tree.pos[b])
        wp = om[par]
        w_in = _mv(ops, RT, wp)
        vb = _mv(ops, RT, v[par] + cross(ops, wp, r))
        ab = _mv(ops, RT, ac[par] + cross(ops, al[par], r) + cross(ops, wp, cross(ops, wp, r)))
        alb = _mv(ops, RT, al[par])
        if jt == "hinge":
            ax = ops.const(tree.axis[b])
            qd, qdd = qvel[tree.vadr[b]], qacc[tree.vadr[b]]
            wb = w_in + ax * qd
            alb = alb + ax * qdd + cross(ops, w_in, ax * qd)
        else:
            wb = w_in
        om.append(wb)
        v.append(vb)
        al.append(alb)
        ac.append(ab)
        Rrels.append(Rrel)
        Rw.append(Rw[par] @ Rrel)
    return om, v, al, ac, Rrels, Rw


def site_velocity(tree: Tree, ops, qpos, qvel, name: str):
    """World linear velocity (3,) of a site and world angular velocity (3,) of its body."""
    zeros = [0.0] * tree.nv
    om, v, _, _, _, Rw = _velocities(tree, ops, qpos, qvel, zeros, gravity=False)
    b, sp, _ = tree.sites[name]
    s = ops.const(sp)
    return _mv(ops, Rw[b], v[b] + cross(ops, om[b], s)), _mv(ops, Rw[b], om[b])


def site_bias_acceleration(tree: Tree, ops, qpos, qvel, name: str):
    """World acceleration (3,) of a site at qacc = 0, no gravity: the Jdot qdot term."""
    zeros = [0.0] * tree.nv
    om, v, al, ac, _, Rw = _velocities(tree, ops, qpos, qvel, zeros, gravity=False)
    b, sp, _ = tree.sites[name]
    s = ops.const(sp)
    # classical acceleration of a point fixed in the body
    return _mv(ops, Rw[b], ac[b] + cross(ops, al[b], s) + cross(ops, om[b], cross(ops, om[b], s)))


# --------------------------------------------------------------------------
# Dynamics
# --------------------------------------------------------------------------
def rnea(tree: Tree, ops, qpos, qvel, qacc, gravity: bool = True):
    """Generalised forces (nv,) of the rigid bodies: D_rb qacc + C qvel + g (no armature, no passive)."""
    om, v, al, ac, Rrels, _ = _velocities(tree, ops, qpos, qvel, qacc, gravity)
    nb = tree.nbody
    f = [None] * nb
    n = [None] * nb
    for b in range(1, nb):
        c = ops.const(tree.com[b])
        I = ops.const(tree.inertia[b])
        a_c = ac[b] + cross(ops, al[b], c) + cross(ops, om[b], cross(ops, om[b], c))
        f[b] = tree.mass[b] * a_c
        n[b] = _mv(ops, I, al[b]) + cross(ops, om[b], _mv(ops, I, om[b])) + cross(ops, c, f[b])
    tau = [None] * tree.nv
    for b in range(nb - 1, 0, -1):
        jt = tree.jtype[b]
        if jt == "hinge":
            tau[tree.vadr[b]] = ops.dot(ops.const(tree.axis[b]), n[b])
        elif jt == "free":
            va = tree.vadr[b]
            fw = _mv(ops, Rrels[b], f[b])
            for k in range(3):
                tau[va + k] = fw[k]
                tau[va + 3 + k] = n[b][k]
        par = tree.parent[b]
        if par > 0:
            fr = _mv(ops, Rrels[b], f[b])
            f[par] = f[par] + fr
            n[par] = n[par] + _mv(ops, Rrels[b], n[b]) + cross(ops, ops.const(tree.pos[b]), fr)
    return ops.concat(tau)


def passive_force(tree: Tree, ops, qpos, qvel):
    """MuJoCo's qfrc_passive for this model: -k (q - springref) - b qd on hinge dofs (nv,)."""
    out = []
    for d in range(tree.nv):
        out.append(0.0 * qvel[d])
    for b in range(1, tree.nbody):
        if tree.jtype[b] == "hinge":
            d = tree.vadr[b]
            out[d] = -tree.stiffness[d] * (qpos[tree.qadr[b]] - tree.springref[d]) - tree.damping[d] * qvel[d]
        elif tree.jtype[b] == "free":
            for k in range(6):
                d = tree.vadr[b] + k
                out[d] = -tree.damping[d] * qvel[d]
    return ops.concat(out)


def bias_force(tree: Tree, ops, qpos, qvel):
    """H(q, qd) of eq. 1: Coriolis + gravity - passive forces (nv,)."""
    return rnea(tree, ops, qpos, qvel, [0.0] * tree.nv, gravity=True) - passive_force(tree, ops, qpos, qvel)


def mass_matrix_numpy(tree: Tree, qpos) -> np.ndarray:
    """D(q) (nv, nv) with armature, column by column (NumPy; for checks)."""
    z = np.zeros(tree.nv)
    cols = [rnea(tree, NumpyOps, qpos, z, np.eye(tree.nv)[j], gravity=False) for j in range(tree.nv)]
    return np.stack(cols, axis=1) + np.diag(tree.armature)
