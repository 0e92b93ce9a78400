"""The standing robot under a fixed joint PD hold, in MuJoCo C and in MJX.

The PD hold acts on the 10 motors only (springs and tarsus stay passive):
    tau_joint = Kp (q_ref - q) - Kd qdot,  ctrl = tau_joint / gear  (clipped to the motor limits).
Control runs at 1 kHz, physics at the model's timestep.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..model import spec
from ..model.hold import STAND_KD, STAND_KP, pd_hold_ctrl  # noqa: F401 (re-exported)

CONTROL_DT = 0.001  # [s]


@dataclasses.dataclass
class StandResult:
    survived: bool
    seconds: float
    pelvis_height_min: float
    pelvis_height_final: float
    constraint_residual_max: float  # max |achilles length - 0.5012| over the run [m]
    nan: bool
    wall_seconds: float
    engine: str
    compile_seconds: float = 0.0

    def summary(self) -> dict:
        return dataclasses.asdict(self)


def _achilles_ids(m):
    return np.array([m.tendon(f"{s}_achilles").id for s in spec.SIDES])


#: Height above the keyframe from which the robot is dropped [m].
DROP_HEIGHT = 0.02


def initial_data(m, key: str = "stand", drop: float = DROP_HEIGHT):
    """MjData at the keyframe, raised by `drop` (feet in the air), after mj_forward."""
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(key).id)
    d.qpos[2] += drop
    mujoco.mj_forward(m, d)
    return d


def stand_mujoco(m, seconds: float = 2.0, key: str = "stand", drop: float = DROP_HEIGHT) -> StandResult:
    """Drop the robot from its keyframe in MuJoCo C and hold it for `seconds`.

    The hold is the keyframe's ctrl (the static motor torques) plus the joint PD
    towards the keyframe's qpos.
    """
    import mujoco

    d = initial_data(m, key, drop)
    q_ref, u_ff = m.key(key).qpos.copy(), m.key(key).ctrl.copy()
    tid = _achilles_ids(m)
    n_sub = int(round(CONTROL_DT / m.opt.timestep))
    hmin, res, nan = np.inf, 0.0, False
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / CONTROL_DT))):
        d.ctrl[:] = pd_hold_ctrl(m, d.qpos, d.qvel, q_ref, np, u_ff)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)):
            nan = True
            break
        hmin = min(hmin, d.qpos[2])
        res = max(res, float(np.abs(d.ten_length[tid] - spec.ACHILLES_LENGTH).max()))
    wall = time.perf_counter() - t0
    return StandResult(
        survived=bool(not nan and hmin > 0.6), seconds=seconds, pelvis_height_min=float(hmin),
        pelvis_height_final=float(d.qpos[2]), constraint_residual_max=res, nan=nan,
        wall_seconds=wall, engine="mujoco",
    )


def make_mjx_stand(m, n_control_steps: int):
    """A pure function (mjx_model, mjx_data, q_ref, u_ff) -> (final data, (heights, residuals, finite)).

    Not jitted here: the caller jits (and vmaps) it.
    """
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    tid = jnp.asarray(_achilles_ids(m))
    n_sub = int(round(CONTROL_DT / m.opt.timestep))

    def run(mx, dx, q_ref, u_ff):
        def control_step(dx, _):
            ctrl = pd_hold_ctrl(m, dx.qpos, dx.qvel, q_ref, jnp, u_ff)
            dx = dx.replace(ctrl=ctrl)
            dx = jax.lax.fori_loop(0, n_sub, lambda _, d: mjx.step(mx, d), dx)
            res = jnp.max(jnp.abs(dx.ten_length[tid] - spec.ACHILLES_LENGTH))
            return dx, (dx.qpos[2], res, jnp.all(jnp.isfinite(dx.qpos)))

        return jax.lax.scan(control_step, dx, None, length=n_control_steps)

    return run


def stand_mjx(m, seconds: float = 2.0, key: str = "stand", drop: float = DROP_HEIGHT) -> StandResult:
    """Drop the robot from its keyframe in MJX (float32, jitted) and hold it for `seconds`.

    wall_seconds counts the run alone; compile_seconds the jit compilation.
    """
    import jax
    from mujoco import mjx

    d = initial_data(m, key, drop)
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    n = int(round(seconds / CONTROL_DT))
    q_ref = jax.numpy.asarray(m.key(key).qpos, dtype=dx.qpos.dtype)
    u_ff = jax.numpy.asarray(m.key(key).ctrl, dtype=dx.qpos.dtype)
    t0 = time.perf_counter()
    run = jax.jit(make_mjx_stand(m, n)).lower(mx, dx, q_ref, u_ff).compile()
    t1 = time.perf_counter()
    dx_final, (h, res, finite) = jax.block_until_ready(run(mx, dx, q_ref, u_ff))
    wall = time.perf_counter() - t1
    h, res, finite = np.asarray(h), np.asarray(res), np.asarray(finite)
    nan = not bool(finite.all())
    ok = finite.copy()
    return StandResult(
        survived=bool(not nan and h.min() > 0.6), seconds=seconds,
        pelvis_height_min=float(np.nanmin(np.where(ok, h, np.nan))) if ok.any() else float("nan"),
        pelvis_height_final=float(h[-1]), constraint_residual_max=float(np.nanmax(np.where(ok, res, np.nan))) if ok.any() else float("nan"),
        nan=nan, wall_seconds=wall, engine="mjx", compile_seconds=t1 - t0,
    )
