"""The mirror stage of a library build: the gait at (vx, -vy) is the mirror image of the solved gait
at (vx, vy) (hzd_jax.gaitlib.symmetry.mirror_record), so the optimizer solves only vy >= 0.

    python -m hzd_jax.gaitbuild.mirror BUILD_DIR     (the stage alone, over every gait in BUILD_DIR)

A mirrored gait file carries `mirrored_from` [vx, vy] in its stats and its MuJoCo inverse-dynamics
residual (`hzd_jax.gait.check.dynamics_residual_mujoco`: the model is symmetric up to the URDF's
pelvis, about 5e-4 of the torque limit); its status file gets an attempt with worker "mirror".
Mirror images are kept in step with their sources: a mirror whose source changed since it was
written (a polished source, or a run killed between the two writes) is rewritten. Every write
holds the target gait's lock and is atomic, so the stage resumes by running it again.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from ..gait.check import dynamics_residual_mujoco
from ..gaitlib.record import COEF_FIELDS, TRAJ_FIELDS, GaitRecord
from ..gaitlib.symmetry import mirror_record
from .build import _append_attempt, _flock, _now, gait_path, gait_stem, read_status, status_path


def write_mirror(build_dir, rec: GaitRecord, model, **status_extra) -> GaitRecord:
    """Write the mirror image of the solved gait rec at (vx, -vy) into build_dir, with its MuJoCo
    inverse-dynamics residual, and append a status entry saying so (status_extra adds keys). The caller
    holds the lock of the gait at (vx, -vy). Returns the written record."""
    bd = Path(build_dir)
    mg = mirror_record(rec)
    mg.stats["dynamics_residual_mujoco"] = dynamics_residual_mujoco(model, mg)
    mg.meta["build_warm_from"] = None
    mg.save(gait_path(bd, rec.vx, -rec.vy))
    sp = status_path(bd, rec.vx, -rec.vy)
    n = len(read_status(sp).get("attempts", [])) if sp.exists() else 0
    now = _now()
    st = mg.stats
    _append_attempt(sp, rec.vx, -rec.vy, {
        "attempt": n + 1, "warm_from": None, "mirrored_from": [rec.vx, rec.vy], "success": True,
        "status": st.get("status"), "iterations": st.get("iterations"), "objective": st.get("objective"),
        "seconds": st.get("seconds"), "max_constraint_violation": st.get("max_constraint_violation"),
        "error": None, "wall_seconds": 0.0, "started": now, "finished": now, "worker": "mirror", **status_extra})
    return mg


def is_mirror_of(target: GaitRecord, rec: GaitRecord) -> bool:
    """Whether target was written by mirroring rec as it is now (same source speed, arrays and solver stats)."""
    src = target.stats.get("mirrored_from")
    if src is None or not np.allclose(src, [rec.vx, rec.vy], atol=1e-9, rtol=0):
        return False
    mg = mirror_record(rec)

    def stats(r):  # as written to the file (NaN equal to NaN); the residual is computed per mirror
        return json.dumps({k: v for k, v in r.stats.items() if k != "dynamics_residual_mujoco"}, sort_keys=True,
                          default=float)

    return stats(mg) == stats(target) and all(
        np.array_equal(getattr(mg, k), getattr(target, k)) for k in COEF_FIELDS + ("x0",) + TRAJ_FIELDS)


def mirror_build_dir(build_dir, vx_axis=None, vy_axis=None, write_missing: bool = True,
                     progress: Callable[[str], None] | None = None) -> list[tuple[float, float]]:
    """Mirror the solved vy > 0 gaits of build_dir onto -vy: write the mirror where no gait is (with
    write_missing) and rewrite a mirror whose source changed; a gait at -vy solved by the optimizer is
    left alone. With vx_axis / vy_axis only grid points of that grid are written. Returns the speeds
    written."""
    from ..model.assets import load_model

    bd = Path(build_dir)
    say = progress or (lambda s: None)

    def on_grid(v, axis):
        return axis is None or bool(np.any(np.abs(np.asarray(axis) - v) < 1e-6))

    model, written = None, []
    for gp in sorted(bd.glob("gait_vx*_vy+*.npz")):
        rec = GaitRecord.load(gp)
        if rec.vy <= 0 or not (on_grid(rec.vx, vx_axis) and on_grid(rec.vy, vy_axis) and on_grid(-rec.vy, vy_axis)):
            continue
        with _flock(bd / "locks" / f"{gait_stem(rec.vx, -rec.vy)}.lock"):
            target = gait_path(bd, rec.vx, -rec.vy)
            if target.exists():
                old = GaitRecord.load(target)
                if old.stats.get("mirrored_from") is None or is_mirror_of(old, rec):
                    continue
                extra = {"replaced": True, "resynced": True}
            elif write_missing:
                extra = {}
            else:
                continue
            model = model if model is not None else load_model("flat")
            write_mirror(bd, rec, model, **extra)
        written.append((rec.vx, -rec.vy))
        say(f"mirror ({rec.vx:+.2f}, {rec.vy:+.2f}) -> ({rec.vx:+.2f}, {-rec.vy:+.2f})"
            + (" (rewritten: its source changed)" if extra else ""))
    return written


if __name__ == "__main__":  # python -m hzd_jax.gaitbuild.mirror BUILD_DIR
    import sys

    for vx, vy in mirror_build_dir(sys.argv[1]):
        print(f"mirrored -> ({vx:+.2f}, {vy:+.2f})")
