"""Plant-only model changes for the walking experiments (the controller keeps its nominal model)."""

from __future__ import annotations

import json

PLANT_DAMPING_HELP = ('JSON {joint name suffix: damping [N m s/rad]} for the simulated plant only (the controller keeps '
                      'the nominal model), e.g. \'{"_foot": 1.0}\'')


def apply_joint_damping(m, spec: str | dict | None) -> dict | None:
    """Set m.dof_damping of every hinge whose name ends with a key of spec (JSON text or dict); returns the dict."""
    if not spec:
        return None
    import mujoco

    spec = json.loads(spec) if isinstance(spec, str) else dict(spec)
    for suffix, value in spec.items():
        hit = [j for j in range(m.njnt) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "").endswith(suffix)]
        if not hit:
            raise ValueError(f"plant damping: no joint name ends with {suffix!r}")
        for j in hit:
            m.dof_damping[m.jnt_dofadr[j]] = float(value)
    return spec
