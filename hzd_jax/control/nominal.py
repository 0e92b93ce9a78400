"""The controller's nominal model: everything Sec. IV needs from (qpos, qvel), in JAX.

From one forward-kinematics pass (tree.forward_kinematics) the Jacobians are
assembled geometrically and vectorized (a hinge's column is a_j x (x - p_j) for
a point, a_j for a rotation; the free joint's linear columns are the identity,
its angular ones R_pelvis, since MuJoCo's base angular velocity is in the body
frame). Measured on this 2-core CPU (benchmarks/control_step.py, a first try):
jax.jacfwd of the scalar tree code took 17.5 s to compile and 950 us per call;
this assembly is exact to float64 round-off against the CasADi twin and
mj_fullM (tests/test_control_model.py) and far cheaper.

Quantities, for a stance side:
    y (9,)   y^a(q) in spec.OUTPUT_NAMES order [rad or m] (same definitions as outputs.py)
    Jy (9, nv)  dy^a/dq acting on qvel
    Jc (11, nv) constraints of Sec. IV-A: stance sole x, y, z, pitch, yaw (eq. 3),
                achilles rods left, right (eq. 5), springs of both legs held at their
                current deflection (eq. 6; rows selecting shin and heel spring dofs)
    D (nv, nv)  inertia incl. armature (= mj_fullM), by the composite sum
                sum_b m_b Jv_b^T Jv_b + Jw_b^T I_b Jw_b over the bodies' centres of mass
    H (nv,)     Coriolis + gravity - passive (= qfrc_bias - qfrc_passive; tree.bias_force)
Float32 or float64 follows the inputs. Hashable by identity (a static argument).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..model import spec
from ..model.outputs import LegIndex, leg_vector
from ..model.tree import JaxOps as O
from ..model.tree import Tree, bias_force, forward_kinematics

N_SOLE = 5
N_ACH = 2
N_SPRING = 4
#: rows of the constraint Jacobian of Sec. IV-A: stance sole 5, achilles 2, springs 4
N_CONSTRAINT = N_SOLE + N_ACH + N_SPRING


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class Kinematics:
    """What the controller needs from q for one stance side.

    y: (9,) actual outputs y^a(q) [rad or m]; Jy: (9, nv) dy^a/dq acting on qvel
    Jc: (11, nv) constraint Jacobian [stance sole 5; achilles 2; springs 4]
    sole_st, sole_sw: (3,) world positions of the stance and swing soles [m]
    sole_st_yaw: () stance sole yaw [rad]
    pelvis: (3,) world position of the pelvis origin [m]
    foot_low_st, foot_low_sw: () lowest of the toe and heel points of the stance / swing foot [m]
    J_roll: (1, nv) rate of the stance sole's roll (not a contact constraint of the
        line foot; used to express outputs on the stance manifold, eq. 21)
    """

    y: jax.Array
    Jy: jax.Array
    Jc: jax.Array
    sole_st: jax.Array
    sole_sw: jax.Array
    sole_st_yaw: jax.Array
    pelvis: jax.Array
    foot_low_st: jax.Array
    foot_low_sw: jax.Array
    J_roll: jax.Array

    def tree_flatten(self):
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self)), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(*children)


def _skew(r):
    z = jnp.zeros_like(r[..., 0])
    return jnp.stack([
        jnp.stack([z, -r[..., 2], r[..., 1]], -1),
        jnp.stack([r[..., 2], z, -r[..., 0]], -1),
        jnp.stack([-r[..., 1], r[..., 0], z], -1),
    ], -2)


def _yaw_pitch_roll(R):
    """ZYX Euler angles (yaw, pitch, roll) of a rotation matrix."""
    yaw = jnp.arctan2(R[1, 0], R[0, 0])
    pitch = jnp.arctan2(-R[2, 0], jnp.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2))
    roll = jnp.arctan2(R[2, 1], R[2, 2])
    return yaw, pitch, roll


def _euler_rate_rows(yaw, pitch):
    """Rows (3, 3) mapping world angular velocity to (roll, pitch, yaw) rates (ZYX)."""
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    cp, tp = jnp.cos(pitch), jnp.tan(pitch)
    z, o = jnp.zeros_like(yaw), jnp.ones_like(yaw)
    return jnp.stack([
        jnp.stack([cy / cp, sy / cp, z]),
        jnp.stack([-sy, cy, z]),
        jnp.stack([tp * cy, tp * sy, o]),
    ])


def select(pred, on_true, on_false):
    """Pytree-wise jnp.where with a scalar (traced) predicate."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)


class NominalModel:
    """Pure functions of the controller's nominal model (tree constants are static NumPy)."""

    def __init__(self, tree: Tree, ctrl_limit: np.ndarray):
        t = tree
        if t.jtype[1] != "free" or any(t.jtype[b] != "hinge" for b in range(2, t.nbody)):
            raise ValueError("NominalModel expects a free pelvis (body 1) and hinge joints on every other body")
        self.tree = t
        self.nv = t.nv
        self.B_np = t.B()
        self.gear = np.asarray(t.gear, float)
        #: (nu,) motor torque limits [N m] (motor side, symmetric)
        self.ctrl_limit = np.asarray(ctrl_limit, float)
        self.spring_dofs = np.array(spec.SPRING_QVEL["left"] + spec.SPRING_QVEL["right"])
        self.legs = {s: LegIndex(t, s) for s in spec.SIDES}
        nb = t.nbody
        # hinge bodies 2.. and their dofs; ancestor mask anc[b, k]: hinge k moves body b
        self.hbody = np.arange(2, nb)
        hdof = [int(t.vadr[b]) for b in self.hbody]
        if hdof != list(range(6, t.nv)):
            raise ValueError("NominalModel expects the hinge dofs 6..nv-1 in body order")
        self.hdof = slice(6, t.nv)
        anc = np.zeros((nb, len(self.hbody)))
        for b in range(2, nb):
            a = b
            while a > 1:
                anc[b, list(self.hbody).index(a)] = 1.0
                a = t.parent[a]
        self.anc = anc
        self.axis = t.axis[self.hbody]  # (nh, 3) body frame
        self.S_spring = np.zeros((N_SPRING, t.nv))
        self.S_spring[np.arange(N_SPRING), self.spring_dofs] = 1.0

    @classmethod
    def from_mjmodel(cls, m) -> "NominalModel":
        from ..model.tree import tree_from_mjmodel

        return cls(tree_from_mjmodel(m), np.asarray(m.actuator_ctrlrange)[:, 1])

    # ------------------------------------------------------------ geometry
    def _frames(self, qpos):
        R, p = forward_kinematics(self.tree, O, qpos)
        R = jnp.stack(R[1:])  # (nb-1, 3, 3) bodies 1.. (pelvis first)
        p = jnp.stack(p[1:])
        return R, p

    def _hinges(self, R, p):
        """World axes a (nh, 3) and joint origins (nh, 3) of the hinges."""
        Rh, ph = R[1:], p[1:]
        a = jnp.einsum("hij,hj->hi", Rh, jnp.asarray(self.axis, R.dtype))
        return a, ph

    def _point_jac(self, R, p, a, ph, x, body):
        """Translational Jacobian (3, nv) of world point x (3,) fixed on `body` (static int)."""
        r = x - p[0]
        cols_h = jnp.cross(a, x[None, :] - ph) * jnp.asarray(self.anc[body], x.dtype)[:, None]  # (nh, 3)
        J = jnp.zeros((3, self.nv), x.dtype)
        J = J.at[:, 0:3].set(jnp.eye(3, dtype=x.dtype))
        J = J.at[:, 3:6].set(-_skew(r) @ R[0])
        return J.at[:, self.hdof].set(cols_h.T)

    def _rot_jac(self, R, a, body, dtype):
        """Rotational Jacobian (3, nv) (world angular velocity) of `body`."""
        J = jnp.zeros((3, self.nv), dtype)
        J = J.at[:, 3:6].set(R[0])
        return J.at[:, self.hdof].set((a * jnp.asarray(self.anc[body], dtype)[:, None]).T)

    def _site(self, R, p, name):
        b, sp, sr = self.tree.sites[name]
        return b, p[b - 1] + R[b - 1] @ jnp.asarray(sp, p.dtype), R[b - 1] @ jnp.asarray(sr, p.dtype)

    # ------------------------------------------------------------ per-side pieces
    def _leg_geometry(self, qpos, side):
        """(length, pitch) of the undeflected leg and their gradients w.r.t. (hip pitch, knee)."""
        leg = self.legs[side]
        ihp, ik = leg.q["hip_pitch"], leg.q["knee"]

        def f(hk):
            q = qpos.at[ihp].set(hk[0]).at[ik].set(hk[1])
            psi = leg_vector(self.tree, O, q, leg)
            return jnp.stack([jnp.sqrt(jnp.dot(psi, psi)), jnp.arctan2(psi[0], psi[2])])

        hk = jnp.stack([qpos[ihp], qpos[ik]])
        jac, val = jax.jacfwd(lambda x: (f(x),) * 2, has_aux=True)(hk)
        return val, jac  # (2,), (2, 2) [d(len, pitch)/d(hp, knee)]

    def kinematics(self, qpos, stance_right) -> Kinematics:
        """Outputs, their Jacobian and the constraint Jacobian for the stance side (traced bool ok)."""
        kl, kr = self.kinematics_both(qpos)
        return select(stance_right, kr, kl)

    def kinematics_both(self, qpos) -> tuple[Kinematics, Kinematics]:
        """(Kinematics for left stance, for right stance) from one kinematics pass."""
        dt = qpos.dtype
        nv = self.nv
        R, p = self._frames(qpos)
        a, ph = self._hinges(R, p)
        yaw_b, pitch_b, roll_b = _yaw_pitch_roll(R[0])
        E_b = _euler_rate_rows(yaw_b, pitch_b) @ R[0]  # (3, 3) d(roll, pitch, yaw)/d(omega_body)

        sole, sole_rows, legs = {}, {}, {}
        for side in spec.SIDES:
            b, x, Rs = self._site(R, p, f"{side}_sole")
            yaw_s, pitch_s, _ = _yaw_pitch_roll(Rs)
            Jp = self._point_jac(R, p, a, ph, x, b)
            Jr = self._rot_jac(R, a, b, dt)
            E_s = _euler_rate_rows(yaw_s, pitch_s)
            sole[side] = (x, yaw_s, pitch_s)
            sole_rows[side] = (jnp.concatenate([Jp, E_s[1:3] @ Jr], axis=0), E_s[1] @ Jr, E_s[0:1] @ Jr)
            legs[side] = self._leg_geometry(qpos, side)

        ach_rows = []
        for side in spec.SIDES:
            b1, x1, _ = self._site(R, p, f"{side}_thigh_connector")
            b2, x2, _ = self._site(R, p, f"{side}_heel_spring_end")
            e = x1 - x2
            d = jnp.sqrt(jnp.dot(e, e))
            ach_rows.append((e / d) @ (self._point_jac(R, p, a, ph, x1, b1) - self._point_jac(R, p, a, ph, x2, b2)))
        J_ach = jnp.stack(ach_rows)

        def side_outputs(st):
            sw = spec.other(st)
            Lst, Lsw = self.legs[st], self.legs[sw]
            (ll_st, _), G_st = legs[st]
            (ll_sw, lp_sw), G_sw = legs[sw]
            q = lambda leg, j: qpos[leg.q[j]]  # noqa: E731
            y = jnp.stack([roll_b, pitch_b, q(Lst, "hip_yaw"), ll_st, ll_sw, lp_sw,
                           q(Lsw, "hip_roll"), q(Lsw, "hip_yaw"), sole[sw][2]])
            J = jnp.zeros((9, nv), dt)
            J = J.at[0, 3:6].set(E_b[0]).at[1, 3:6].set(E_b[1])
            J = J.at[2, spec.qvel_index(st, "hip_yaw")].set(1.0)
            hp_st, k_st = spec.qvel_index(st, "hip_pitch"), spec.qvel_index(st, "knee")
            hp_sw, k_sw = spec.qvel_index(sw, "hip_pitch"), spec.qvel_index(sw, "knee")
            J = J.at[3, hp_st].set(G_st[0, 0]).at[3, k_st].set(G_st[0, 1])
            J = J.at[4, hp_sw].set(G_sw[0, 0]).at[4, k_sw].set(G_sw[0, 1])
            J = J.at[5, hp_sw].set(G_sw[1, 0]).at[5, k_sw].set(G_sw[1, 1])
            J = J.at[6, spec.qvel_index(sw, "hip_roll")].set(1.0)
            J = J.at[7, spec.qvel_index(sw, "hip_yaw")].set(1.0)
            J = J.at[8].set(sole_rows[sw][1])
            return y, J

        S = jnp.asarray(self.S_spring, dt)
        low = {s: jnp.minimum(self._site(R, p, f"{s}_toe")[1][2], self._site(R, p, f"{s}_heel")[1][2]) for s in spec.SIDES}

        def kin(st):
            sw = spec.other(st)
            y, J = side_outputs(st)
            Jc = jnp.concatenate([sole_rows[st][0], J_ach, S], axis=0)
            return Kinematics(y=y, Jy=J, Jc=Jc, sole_st=sole[st][0], sole_sw=sole[sw][0],
                              sole_st_yaw=sole[st][1], pelvis=p[0], foot_low_st=low[st], foot_low_sw=low[sw],
                              J_roll=sole_rows[st][2])

        return kin("left"), kin("right")

    # ------------------------------------------------------------ dynamics
    def mass_matrix(self, qpos):
        """D(q) (nv, nv) incl. armature (= mj_fullM), by sum over bodies of their COM Jacobians."""
        t = self.tree
        dt = qpos.dtype
        R, p = self._frames(qpos)
        a, ph = self._hinges(R, p)
        com = p + jnp.einsum("bij,bj->bi", R, jnp.asarray(t.com[1:], dt))  # (nb-1, 3)
        anc = jnp.asarray(self.anc[1:], dt)  # (nb-1, nh)
        cols_h = jnp.cross(a[None], com[:, None, :] - ph[None]) * anc[..., None]  # (nb-1, nh, 3)
        nb1 = com.shape[0]
        Jv = jnp.zeros((nb1, 3, self.nv), dt)
        Jv = Jv.at[:, :, 0:3].set(jnp.eye(3, dtype=dt))
        Jv = Jv.at[:, :, 3:6].set(-_skew(com - p[0]) @ R[0])
        Jv = Jv.at[:, :, self.hdof].set(jnp.swapaxes(cols_h, 1, 2))
        Jw = jnp.zeros((nb1, 3, self.nv), dt)
        Jw = Jw.at[:, :, 3:6].set(jnp.broadcast_to(R[0], (nb1, 3, 3)))
        Jw = Jw.at[:, :, self.hdof].set(jnp.swapaxes(a[None] * anc[..., None], 1, 2))
        Iw = R @ jnp.asarray(t.inertia[1:], dt) @ jnp.swapaxes(R, 1, 2)
        m = jnp.asarray(t.mass[1:], dt)
        D = jnp.einsum("b,bin,bim->nm", m, Jv, Jv) + jnp.einsum("bin,bij,bjm->nm", Jw, Iw, Jw)
        return D + jnp.diag(jnp.asarray(t.armature, dt))

    def bias(self, qpos, qvel):
        """H(q, qd) (nv,) = qfrc_bias - qfrc_passive."""
        return bias_force(self.tree, O, qpos, qvel)

    def B(self, dtype=jnp.float32):
        """(nv, nu) actuation matrix (gear ratios)."""
        return jnp.asarray(self.B_np, dtype)


__all__ = ["NominalModel", "Kinematics", "N_CONSTRAINT", "select"]
