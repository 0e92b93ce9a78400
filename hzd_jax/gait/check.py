"""Dynamic consistency of a gait with the simulator: MuJoCo's inverse dynamics along the solution."""

from __future__ import annotations

import mujoco
import numpy as np

from ..gaitlib.record import GaitRecord
from ..model import spec
from ..model.mjutil import tendon_jacobian


def _sole_jacobian(m, d, side: str) -> np.ndarray:
    """(5, nv) Jacobian of (sole x, y, z, ZYX pitch, ZYX yaw) from MuJoCo's own site Jacobians."""
    sid = m.site(f"{side}_sole").id
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, sid)
    R = d.site_xmat[sid].reshape(3, 3)
    yaw = np.arctan2(R[1, 0], R[0, 0])
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    # R = Rz(yaw) Ry(pitch) Rx(roll): with w' = Rz(yaw)^T w, pitch' = w'_y, yaw' = w'_z + tan(pitch) w'_x
    row_pitch = np.array([-s, c, 0.0]) @ jr
    row_yaw = np.array([np.tan(pitch) * c, np.tan(pitch) * s, 1.0]) @ jr
    return np.vstack([jp, row_pitch, row_yaw])


def constraint_jacobian(m, d, stance: str) -> np.ndarray:
    """(9, nv): stance sole (5), achilles rods (2), swing-leg springs (2), all from MuJoCo C."""
    swing = spec.other(stance)
    tids = [m.tendon(f"{s}_achilles").id for s in spec.SIDES]
    Jspr = np.zeros((2, m.nv))
    Jspr[[0, 1], list(spec.SPRING_QVEL[swing])] = 1.0
    return np.vstack([_sole_jacobian(m, d, stance), tendon_jacobian(m, d)[tids], Jspr])


def dynamics_residual_mujoco(m, rec: GaitRecord) -> float:
    """Worst torque error of the gait against MuJoCo's inverse dynamics, as a fraction of the limit.

    At each node MuJoCo C computes with mj_inverse (constraint solver disabled) the
    generalized force needed for the gait's (qpos, qvel, qacc); subtracting the
    gait's constraint forces J^T lam (J from MuJoCo's Jacobians) leaves the actuator
    force B u. Returned: max over nodes of max(|u_mujoco - u_gait| / motor limit on the
    actuated rows, |residual| / (gear x motor limit of the hip pitch) on the 12
    unactuated rows), so an error in the passive rows (springs, tarsus, base) counts too.
    """
    lam_nodes = np.asarray(rec.meta["solver_extra"]["lam_nodes"])  # (2, N, 9)
    d = mujoco.MjData(m)
    saved = m.opt.disableflags
    m.opt.disableflags = saved | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    try:
        B = np.zeros((m.nv, m.nu))
        B[list(spec.ACTUATED_QVEL), range(m.nu)] = m.actuator_gear[:, 0]
        lim = m.actuator_ctrlrange[:, 1]
        worst = 0.0
        for i, stance in enumerate(spec.SIDES):
            for k in range(rec.qpos.shape[1]):
                d.qpos[:], d.qvel[:], d.qacc[:] = rec.qpos[i, k], rec.qvel[i, k], rec.qacc[i, k]
                mujoco.mj_inverse(m, d)
                J = constraint_jacobian(m, d, stance)
                tau_act = d.qfrc_inverse - J.T @ lam_nodes[i, k]
                u = np.linalg.lstsq(B, tau_act, rcond=None)[0]
                unact = tau_act - B @ rec.ctrl[i, k]
                unact[list(spec.ACTUATED_QVEL)] = 0.0
                worst = max(worst, float(np.abs((u - rec.ctrl[i, k]) / lim).max()),
                            float(np.abs(unact).max() / (m.actuator_gear[2, 0] * lim[2])))
    finally:
        m.opt.disableflags = saved
    return worst
