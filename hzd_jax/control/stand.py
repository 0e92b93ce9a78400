"""The standing controller: a joint PD hold of the 10 motors around the 'stand' keyframe.

    ctrl = clip(u_ff + (kp (q_ref - q) - kd qdot) / gear, ctrl limits)

with the keyframe's static motor torques as u_ff and the controller's *nominal* gears and limits
(NumPy, static). Springs and tarsus stay passive. Its outputs are the 10 actuated joint angles
(tracking error q - q_ref); its phase is a nominal step clock, (t / STEP_TIME) mod 1 (it takes no
steps). `stand` drops the robot from the keyframe and holds it, in either engine (`hzd stand`).
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..interface import CONTROL_DT, STEP_TIME, ControlInfo, ControllerSpec, FailureRule, Obs
from ..model import spec
from ..model.hold import STAND_KD, STAND_KP

#: Height above the keyframe from which `stand` drops the robot [m].
DROP_HEIGHT = 0.02


@dataclasses.dataclass(frozen=True)
class StandParams:
    """Params of the standing hold.

    kp: (10,) joint-side proportional gains per actuator [N m/rad].
    kd: (10,) joint-side derivative gains per actuator [N m s/rad].
    q_ref: (23,) reference qpos (the keyframe) [m, rad].
    u_ff: (10,) motor-side feedforward (the keyframe's static torques) [N m].
    """

    kp: jax.Array = dataclasses.field(metadata={"range": (0.0, 1e5), "unit": "N m/rad"})
    kd: jax.Array = dataclasses.field(metadata={"range": (0.0, 1e4), "unit": "N m s/rad"})
    q_ref: jax.Array = dataclasses.field(metadata={"range": (-10.0, 10.0), "unit": "m or rad"})
    u_ff: jax.Array = dataclasses.field(metadata={"range": (-1e3, 1e3), "unit": "N m"})

    def replace(self, **kw) -> "StandParams":
        return dataclasses.replace(self, **kw)


jax.tree_util.register_dataclass(StandParams, data_fields=["kp", "kd", "q_ref", "u_ff"], meta_fields=[])


@dataclasses.dataclass(frozen=True)
class StandController:
    """The joint PD hold (see the module docstring).

    gear: (10,) nominal gear ratios [-]; ctrl_lo, ctrl_hi: (10,) motor limits [N m].
    """

    gear: np.ndarray
    ctrl_lo: np.ndarray
    ctrl_hi: np.ndarray
    output_names: tuple[str, ...] = spec.ACTUATOR_NAMES

    def init(self, params: StandParams, obs: Obs):
        return ()

    def step(self, params: StandParams, state, obs: Obs):
        qa = np.asarray(spec.ACTUATED_QPOS)
        va = np.asarray(spec.ACTUATED_QVEL)
        err = obs.qpos[qa] - params.q_ref[qa]
        tau = -params.kp * err - params.kd * obs.qvel[va]
        ctrl = jnp.clip(params.u_ff + tau / self.gear, self.ctrl_lo, self.ctrl_hi)
        phase = jnp.mod(obs.time / STEP_TIME, 1.0)
        return ctrl, state, ControlInfo(tracking_error=err, phase=phase, impact=jnp.zeros((), bool))


def make_stand_spec(m, kp=None, kd=None, dtype=jnp.float32) -> ControllerSpec:
    """The standing hold for nominal model m (mujoco.MjModel). kp, kd: (5,) joint-side gains per leg
    joint (hip roll, hip yaw, hip pitch, knee, foot), both legs; None = STAND_KP / STAND_KD."""
    kp = np.asarray(kp if kp is not None else STAND_KP, dtype=float)
    kd = np.asarray(kd if kd is not None else STAND_KD, dtype=float)
    key = m.key("stand")
    params = StandParams(kp=jnp.asarray(np.tile(kp, 2), dtype), kd=jnp.asarray(np.tile(kd, 2), dtype),
                         q_ref=jnp.asarray(key.qpos, dtype), u_ff=jnp.asarray(key.ctrl, dtype))
    ctrl = StandController(gear=np.asarray(m.actuator_gear[:, 0], dtype=np.float32),
                           ctrl_lo=np.asarray(m.actuator_ctrlrange[:, 0], dtype=np.float32),
                           ctrl_hi=np.asarray(m.actuator_ctrlrange[:, 1], dtype=np.float32))
    return ControllerSpec(controller=ctrl, params=params, name="stand",
                          element_names={"kp": spec.ACTUATOR_NAMES, "kd": spec.ACTUATOR_NAMES,
                                         "u_ff": spec.ACTUATOR_NAMES})


def stand(m, seconds: float = 2.0, engine: str = "mjx", drop: float = DROP_HEIGHT,
          failure: FailureRule | None = None) -> dict:
    """Drop the robot `drop` above its keyframe and hold it for `seconds` on the rollout engine
    (engine 'mjx' float32 or 'mujoco' C). The `hzd stand` summary: survived, fail_time, cause,
    pelvis_height_min / _final (absolute pelvis z [m]), constraint_residual_max (|achilles - 0.5012| [m]),
    nan, wall_seconds (the run alone), compile_seconds, engine."""
    from ..sim import engine as eng
    from ..sim.metrics import finalize

    ids = eng.scene_ids(m)
    setup = eng.make_setup(m, ids, seconds, 1.0 / CONTROL_DT, failure)
    sp = make_stand_spec(m)
    key = m.key("stand")
    q0 = key.qpos.copy()
    q0[2] += drop
    v0 = np.zeros(m.nv)
    mass = float(m.body_mass[ids.robot_bodies].sum())
    robot = eng.robot_inputs(sp.params, (0.0, 0.0), mass)
    t0 = time.perf_counter()
    if engine == "mujoco":
        t1 = t0
        met, traj = eng.rollout_mujoco(m, setup, sp.controller, robot, q0, v0)
    elif engine == "mjx":
        import mujoco
        from mujoco import mjx

        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = q0, v0
        mujoco.mj_forward(m, d)
        mx, dx = mjx.put_model(m), mjx.put_data(m, d)
        run = jax.jit(eng.make_rollout(m, setup, sp.controller)).lower(mx, dx, robot).compile()
        t1 = time.perf_counter()
        met, traj = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(run(mx, dx, robot)))
    else:
        raise ValueError(f"engine must be 'mjx' or 'mujoco', got {engine!r}")
    t2 = time.perf_counter()
    row = {k: v[0] for k, v in finalize({k: np.asarray(v)[None] for k, v in dataclasses.asdict(met).items()},
                                        seconds, np.array([mass])).items()}
    alive = np.asarray(traj.alive, bool)
    n = int(alive.sum()) if alive.all() else int(np.argmin(alive)) + 1
    z = np.asarray(traj.qpos)[:n, 2]
    finite = np.isfinite(z)
    return {"survived": bool(row["survived"]), "seconds": float(seconds), "engine": engine,
            "fail_time": None if row["survived"] else float(row["fail_time"]), "cause": str(row["cause"]),
            "pelvis_height_min": float(z[finite].min()) if finite.any() else float("nan"),
            "pelvis_height_final": float(z[-1]), "constraint_residual_max": float(row["achilles_max"]),
            "nan": bool(row["nan"]), "wall_seconds": t2 - t1, "compile_seconds": t1 - t0}


__all__ = ["StandParams", "StandController", "make_stand_spec", "stand", "DROP_HEIGHT"]
