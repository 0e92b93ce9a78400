"""Left/right mirror of gaits: the gait at (vx, -vy) is the relabeled gait at (vx, vy).

The relabeling R (paper eq. 7, hzd_jax.model.mirror) maps a left-stance motion at lateral
velocity vy onto a right-stance motion at -vy. A mirrored record swaps its two domains and
maps every array through R. The robot model is symmetric up to the URDF's pelvis
(CoM y 0.346 mm and small products of inertia), so a mirrored gait meets MuJoCo's inverse
dynamics to about 5e-4 of the torque limit instead of the solver's tolerance (measured by
`hzd_jax.gait.check.dynamics_residual_mujoco`; the library build, hzd_jax.gaitbuild.mirror,
records it in each mirrored record's stats).
"""

from __future__ import annotations

import copy

import numpy as np

from ..model import mirror
from .record import GaitRecord

#: wrench layout [achilles L, achilles R, sole fx, fy, fz, my, mz] -> mirrored
_WRENCH_PERM = np.array([1, 0, 2, 3, 4, 5, 6])
_WRENCH_SIGN = np.array([1, 1, 1, -1, 1, 1, -1], float)
#: solver lam layout [sole x, y, z, pitch, yaw, achilles L, R, swing shin, heel] -> mirrored
_LAM_PERM = np.array([0, 1, 2, 3, 4, 6, 5, 7, 8])
_LAM_SIGN = np.array([1, -1, 1, 1, -1, 1, 1, 1, 1], float)


def mirror_record(rec: GaitRecord) -> GaitRecord:
    """The gait at (vx, -vy): domains swapped, every array relabeled."""
    Rq, Rv, Ru = mirror.qpos_matrix(), mirror.qvel_matrix(), mirror.actuator_matrix()
    sw = [1, 0]  # new domain i comes from old domain 1 - i

    def coef(a, R):  # (2, k, 7) with R acting on k
        return np.einsum("ij,djc->dic", R, a)[sw]

    def traj(a, R):  # (2, N, k)
        return (a @ R.T)[sw]

    xy = np.diag([1.0, -1.0])
    stats = dict(rec.stats)
    stats["mirrored_from"] = [rec.vx, rec.vy]
    meta = copy.deepcopy(rec.meta)
    ex = meta.get("solver_extra", {})
    for k in ("x", "lam_x", "lam_g"):  # primal-dual vectors of the other side's NLP: not valid here
        ex.pop(k, None)
    if "lam_nodes" in ex:
        ln = np.asarray(ex["lam_nodes"])
        ex["lam_nodes"] = (ln[..., _LAM_PERM] * _LAM_SIGN)[sw].tolist()
    if "vplus" in ex:
        ex["vplus"] = (np.asarray(ex["vplus"]) @ Rv.T)[sw].tolist()
    if "Lam" in ex:
        ex["Lam"] = (np.asarray(ex["Lam"])[..., _LAM_PERM] * _LAM_SIGN)[sw].tolist()
    x0 = np.concatenate([rec.x0[:, :23] @ Rq.T, rec.x0[:, 23:] @ Rv.T], axis=1)[sw]
    out = GaitRecord(
        vx=rec.vx, vy=-rec.vy,
        alpha=(rec.alpha * mirror.OUTPUT_SIGN[None, :, None])[sw],
        ddq=coef(rec.ddq, Rv), p_xy=coef(rec.p_xy, xy), v_xy=coef(rec.v_xy, xy), u=coef(rec.u, Ru),
        lam=(rec.lam[:, _WRENCH_PERM] * _WRENCH_SIGN[None, :, None])[sw],
        x0=x0, t=rec.t.copy(), qpos=traj(rec.qpos, Rq), qvel=traj(rec.qvel, Rv), qacc=traj(rec.qacc, Rv),
        ctrl=traj(rec.ctrl, Ru), wrench=(rec.wrench[..., _WRENCH_PERM] * _WRENCH_SIGN)[sw],
        stats=stats, meta=meta,
    )
    return out
