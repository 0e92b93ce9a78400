"""The lab's controller interface, and the controller that exists today (the standing PD hold).

A controller is a pair of pure functions over explicit state (optax-style):

    state = controller.init(params, obs)
    motor_ctrl, state, info = controller.step(params, state, obs)

`obs` is what the robot *measures* (noisy, delayed state, the time and the
joystick command); `params` is a pytree of traced arrays (gains, references) so
that a sweep can batch it; `motor_ctrl` is the motor-side torque (nu,) [N m]
(joint torque = gear x ctrl); `info` carries what the lab's metrics need:
the output tracking error and the gait phase. The lab never looks inside a
controller beyond this.

Two controllers are registered in `CONTROLLERS` (config `controller.kind`): "stand"
(the joint PD hold, started from the standing keyframe) and "walking" (the paper's
Sec. IV controller, hzd_jax/control/, through hzd_jax.control.lab_adapter; started
from its gait's own initial state, chosen per robot from the first command).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from ..model import spec
from ..sim import stand as stand_mod

#: Nominal step time of the gaits [s] (phase tau = (t - t_impact) / STEP_TIME).
STEP_TIME = 0.4


def _pytree(cls, data: tuple[str, ...], meta: tuple[str, ...] = ()):
    return jax.tree_util.register_dataclass(cls, data_fields=list(data), meta_fields=list(meta))


@dataclasses.dataclass(frozen=True)
class Obs:
    """What the controller measures at one control step.

    qpos: (23,) measured joint positions (spec.py layout) [m, rad; quaternion normalized].
    qvel: (22,) measured velocities [m/s, rad/s].
    time: () time since the start of the rollout [s].
    command: (2,) joystick command (vx, vy) [m/s].
    """

    qpos: jax.Array
    qvel: jax.Array
    time: jax.Array
    command: jax.Array


_pytree(Obs, ("qpos", "qvel", "time", "command"))


@dataclasses.dataclass(frozen=True)
class ControlInfo:
    """What a controller reports for the lab's metrics.

    tracking_error: (n_outputs,) actual minus desired output [rad or m].
    phase: () gait phase in [0, 1) [-] (pushes can be timed on it).
    """

    tracking_error: jax.Array
    phase: jax.Array


_pytree(ControlInfo, ("tracking_error", "phase"))


class Controller(Protocol):
    """A controller for the lab: pure init/step (no Python branching on traced values).

    output_names: static names of the entries of ControlInfo.tracking_error.
    """

    output_names: tuple[str, ...]

    def init(self, params: Any, obs: Obs) -> Any: ...

    def step(self, params: Any, state: Any, obs: Obs) -> tuple[jax.Array, Any, ControlInfo]: ...


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A controller plus what a sweep needs around it.

    controller: the Controller.
    params: its nominal params pytree (unbatched).
    scale_gains: pure (params, kp_scale (), kd_scale ()) -> params, the sweep's gain axes.
    library_hash: sha256 of the gait library it reads (None if it reads none).
    name: label.
    initial_state: (command (2,) [m/s]) -> (qpos (23,), qvel (22,)) NumPy, the robot's start on level
        ground for the first command of its schedule (the lab raises it onto the terrain); None = the
        'stand' keyframe at rest.
    library_path: the gait library file it reads (None if it reads none).
    """

    controller: Controller
    params: Any
    scale_gains: Callable[[Any, jax.Array, jax.Array], Any]
    library_hash: str | None
    name: str
    initial_state: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    library_path: str | None = None


# ------------------------------------------------------------------ the standing PD hold
@dataclasses.dataclass(frozen=True)
class StandParams:
    """Params of the standing hold.

    kp: (10,) joint-side proportional gains per actuator [N m/rad].
    kd: (10,) joint-side derivative gains per actuator [N m s/rad].
    q_ref: (23,) reference qpos (the keyframe) [m, rad].
    u_ff: (10,) motor-side feedforward (the keyframe's static torques) [N m].
    """

    kp: jax.Array
    kd: jax.Array
    q_ref: jax.Array
    u_ff: jax.Array


_pytree(StandParams, ("kp", "kd", "q_ref", "u_ff"))


@dataclasses.dataclass(frozen=True)
class StandController:
    """The joint PD hold of hzd_jax.sim.stand with gains as params:

        ctrl = clip(u_ff + (kp (q_ref - q) - kd qdot) / gear, ctrl limits)   on the 10 motors,

    using the controller's *nominal* gears and limits (NumPy, static). Its outputs
    are the 10 actuated joint angles; the tracking error is q - q_ref there.
    Its phase is a nominal step clock, (t / STEP_TIME) mod 1 (it takes no steps).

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
        return ctrl, state, ControlInfo(tracking_error=err, phase=phase)


def _scale_stand(params: StandParams, kp_scale, kd_scale) -> StandParams:
    return dataclasses.replace(params, kp=params.kp * kp_scale, kd=params.kd * kd_scale)


def make_stand(cfg, m, dtype=jnp.float32) -> ControllerSpec:
    """The standing hold for nominal model m (mujoco.MjModel) from a StandControllerConfig."""
    kp = np.asarray(cfg.kp if cfg.kp is not None else stand_mod.STAND_KP, dtype=float)
    kd = np.asarray(cfg.kd if cfg.kd is not None else stand_mod.STAND_KD, dtype=float)
    key = m.key("stand")
    params = StandParams(
        kp=jnp.asarray(np.tile(kp, 2), dtype), kd=jnp.asarray(np.tile(kd, 2), dtype),
        q_ref=jnp.asarray(key.qpos, dtype), u_ff=jnp.asarray(key.ctrl, dtype),
    )
    ctrl = StandController(
        gear=np.asarray(m.actuator_gear[:, 0], dtype=np.float32),
        ctrl_lo=np.asarray(m.actuator_ctrlrange[:, 0], dtype=np.float32),
        ctrl_hi=np.asarray(m.actuator_ctrlrange[:, 1], dtype=np.float32),
    )
    return ControllerSpec(controller=ctrl, params=params, scale_gains=_scale_stand, library_hash=None, name="stand")


# ------------------------------------------------------------------ the walking controller
def walking_params(cfg, params):
    """The walking controller's Params with a WalkingControllerConfig's gains and settings applied."""
    from ..control.controller import PAPER_KD, PAPER_KP

    dt = params.kp.dtype
    a = lambda x: jnp.asarray(np.asarray(x, float), dt)  # noqa: E731
    return params.replace(
        kp=a(cfg.kp if cfg.kp is not None else PAPER_KP), kd=a(cfg.kd if cfg.kd is not None else PAPER_KD),
        fp_kp=a(cfg.fp_kp), fp_kd=a(cfg.fp_kd), fp_limit=a(cfg.fp_limit),
        acc_kp=a(cfg.acc_kp), acc_kv=a(cfg.acc_kv), acc_ki=a(cfg.acc_ki), acc_decay=a(cfg.acc_decay),
        impact_height=a(cfg.impact_height), impact_tau_min=a(cfg.impact_tau_min), tau_max=a(cfg.tau_max),
        stance_foot_pd=a(float(cfg.stance_foot_pd)), pd_coupling=a(cfg.pd_coupling), foot_moment_cap=a(float(cfg.foot_moment_cap)),
        command_rate=a(cfg.command_rate), command_ff=a(cfg.command_ff))


def make_walking(cfg, m, dtype=jnp.float32) -> ControllerSpec:
    """The Sec. IV walking controller for nominal model m from a WalkingControllerConfig: the gait
    library `cfg.library` (checked against the robot model's hash), the config's gains, and the
    gait's own initial state per robot (nearest library gait to the robot's first command)."""
    from ..control.lab_adapter import make_walking_spec
    from ..model import assets
    from .config import resolve_library

    path = resolve_library(cfg.library)
    spec_ = make_walking_spec(m, path, model_hash=assets.file_hash(), dtype=dtype)
    return dataclasses.replace(spec_, params=walking_params(cfg, spec_.params))


#: controller kind (config `controller.kind`) -> factory(controller_config, nominal MjModel) -> ControllerSpec.
CONTROLLERS: dict[str, Callable[..., ControllerSpec]] = {"stand": make_stand, "walking": make_walking}


def make_controller(cfg, m) -> ControllerSpec:
    if cfg.kind not in CONTROLLERS:
        raise ValueError(f"controller.kind {cfg.kind!r} is not available; expected one of {sorted(CONTROLLERS)}")
    return CONTROLLERS[cfg.kind](cfg, m)
