"""Left/right mirror of gaits: the gait at (vx, -vy) is the relabeled gait at (vx, vy).

The relabeling R (paper eq. 7, hzd_jax.model.mirror) maps a left-stance motion at lateral
velocity vy onto a right-stance motion at -vy. A mirrored record swaps its two domains and
maps every array through R. The robot model is symmetric up to the URDF's pelvis
(CoM y 0.346 mm and small products of inertia), so a mirrored gait meets MuJoCo's inverse
dynamics to about 5e-4 of the torque limit instead of the solver's tolerance (measured by
`hzd_jax.gait.check.dynamics_residual_mujoco`, recorded in the mirrored record's stats).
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


def write_mirror(build_dir, rec: GaitRecord, model, **status_extra) -> None:
    """Write the mirror image of the solved gait rec at (vx, -vy) into build_dir, with its MuJoCo
    inverse-dynamics residual, and append a status entry saying so (status_extra adds keys). The caller
    holds the lock of the gait at (vx, -vy)."""
    import datetime
    from pathlib import Path

    from ..gait.check import dynamics_residual_mujoco
    from .build import _append_attempt, gait_path, read_status, status_path

    bd = Path(build_dir)
    mg = mirror_record(rec)
    mg.stats["dynamics_residual_mujoco"] = dynamics_residual_mujoco(model, mg)
    mg.meta["build_warm_from"] = None
    mg.save(gait_path(bd, rec.vx, -rec.vy))
    sp = status_path(bd, rec.vx, -rec.vy)
    n = len(read_status(sp).get("attempts", [])) if sp.exists() else 0
    now = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    st = mg.stats
    _append_attempt(sp, rec.vx, -rec.vy, {
        "attempt": n + 1, "warm_from": None, "mirrored_from": [rec.vx, rec.vy], "success": True,
        "status": st.get("status"), "iterations": st.get("iterations"), "objective": st.get("objective"),
        "seconds": st.get("seconds"), "max_constraint_violation": st.get("max_constraint_violation"),
        "error": None, "wall_seconds": 0.0, "started": now, "finished": now, "worker": "mirror", **status_extra})


def mirror_build_dir(build_dir) -> list[tuple[float, float]]:
    """Complete a library build by symmetry: for every solved gait at vy > 0 in build_dir, write
    the mirrored gait at -vy (with a status entry saying so) unless that gait exists already.

    Lets the optimizer solve only vy >= 0 (95 of the 171 gaits); `hzd gaits build` on the full
    grid then finds the mirrored half solved and assembles the library. Returns the speeds written.
    """
    from pathlib import Path

    from ..model.assets import load_model
    from .build import _flock, gait_path, gait_stem

    bd = Path(build_dir)
    m = load_model("flat")
    written = []
    for gp in sorted(bd.glob("gait_vx*_vy+*.npz")):
        rec = GaitRecord.load(gp)
        if rec.vy <= 0:
            continue
        with _flock(bd / "locks" / f"{gait_stem(rec.vx, -rec.vy)}.lock"):
            if gait_path(bd, rec.vx, -rec.vy).exists():
                continue
            write_mirror(bd, rec, m)
        written.append((rec.vx, -rec.vy))
    return written


if __name__ == "__main__":  # python -m hzd_jax.gaitlib.symmetry BUILD_DIR
    import sys

    for vx, vy in mirror_build_dir(sys.argv[1]):
        print(f"mirrored -> ({vx:+.2f}, {vy:+.2f})")
