"""The interface between controllers, the rollout engine and the lab, and the constants they share.

A controller is a pair of pure functions over explicit state (optax-style):

    state = controller.init(params, obs)
    motor_ctrl, state, info = controller.step(params, state, obs)

`obs` (Obs) is what the robot measures (noisy, delayed state, the time and the joystick
command); `params` is a pytree of arrays (gains, references) so that a sweep can batch it;
`motor_ctrl` is the motor-side torque (nu,) [N m] (joint torque = gear x ctrl); `info`
(ControlInfo) carries what the metrics read: the output tracking error, the gait phase, whether
a step ended, and the controller's own diagnostics. Nothing outside a controller looks inside it
beyond this.

A ControllerSpec is a controller plus what a rollout needs around it (nominal params, start
state, the gait library it reads). FailureRule is the one definition of a failed rollout, used by
`hzd stand`, `hzd walk`, `hzd sweep` and the tuner alike.

This module imports nothing from the rest of the package except the model's layout.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Protocol

import jax
import numpy as np

#: Control period [s]: every controller runs at 1 kHz (paper Sec. IV-C).
CONTROL_DT = 0.001
#: Nominal step time of the gaits [s] (paper Table I); the phase is tau = (t - t_impact) / STEP_TIME.
STEP_TIME = 0.4

#: Failure causes, in the order of the engine's integer codes (results column `cause`).
CAUSES = ("none", "fall", "nan", "joint_limit")
CAUSE_NONE, CAUSE_FALL, CAUSE_NAN, CAUSE_JOINT_LIMIT = range(4)


@dataclasses.dataclass(frozen=True)
class FailureRule:
    """When a rollout counts as failed (checked after every control step).

    min_height: pelvis height above the lowest foot point below which it has fallen [m].
    max_tilt_deg: pelvis tilt (its z axis from vertical) above which it has fallen [deg].
    joint_limit_margin: a leg joint beyond its range by more than this has hit a joint limit [rad].
    max_speed: any |qvel| above this counts as an exploding (NaN-class) rollout [rad/s or m/s].
    """

    min_height: float = 0.55
    max_tilt_deg: float = 60.0
    joint_limit_margin: float = 0.05
    max_speed: float = 200.0

    @property
    def max_tilt(self) -> float:
        """max_tilt_deg in radians."""
        return math.radians(self.max_tilt_deg)


def _pytree(cls, data: tuple[str, ...], meta: tuple[str, ...] = ()):
    return jax.tree_util.register_dataclass(cls, data_fields=list(data), meta_fields=list(meta))


@dataclasses.dataclass(frozen=True)
class Obs:
    """What a controller measures at one control step.

    qpos: (23,) measured generalized positions (hzd_jax.model.spec layout) [m, quaternion, rad].
    qvel: (22,) measured generalized velocities [m/s, rad/s] (base angular velocity in the body frame).
    time: () time since the start of the rollout [s].
    command: (2,) joystick command (vx, vy) [m/s].
    """

    qpos: jax.Array
    qvel: jax.Array
    time: jax.Array
    command: jax.Array

    def replace(self, **kw) -> "Obs":
        return dataclasses.replace(self, **kw)


_pytree(Obs, ("qpos", "qvel", "time", "command"))


@dataclasses.dataclass(frozen=True)
class ControlInfo:
    """What a controller reports at one control step.

    tracking_error: (n_outputs,) actual minus desired output [rad or m].
    phase: () gait phase in [0, 1] [-] (pushes are timed on it).
    impact: () bool, a step ended at this control step (False for a controller that takes no steps).
    extra: the controller's own diagnostics (any pytree; recorded only when a rollout asks for it).
    """

    tracking_error: jax.Array
    phase: jax.Array
    impact: jax.Array
    extra: Any = ()


_pytree(ControlInfo, ("tracking_error", "phase", "impact", "extra"))


class Controller(Protocol):
    """A controller: pure init/step, no Python branching on traced values.

    output_names: static names of the entries of ControlInfo.tracking_error.
    """

    output_names: tuple[str, ...]

    def init(self, params: Any, obs: Obs) -> Any: ...

    def step(self, params: Any, state: Any, obs: Obs) -> tuple[jax.Array, Any, ControlInfo]: ...


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A controller plus what a rollout needs around it.

    controller: the Controller.
    params: its nominal params pytree (unbatched; a dataclass whose array fields are sweep axes
        `controller.<field>`, see hzd_jax.lab.axes).
    library_hash: sha256 of the gait library it reads (None if it reads none).
    name: label.
    initial_state: (command (2,) [m/s]) -> (qpos (23,), qvel (22,)) NumPy, the robot's start on level
        ground for the first command of its schedule (the lab raises it onto the terrain); None = the
        'stand' keyframe at rest.
    library_path: the gait library file it reads (None if it reads none).
    element_names: field -> names of its elements, for axes such as `controller.kp[pelvis_roll]`
        (fields not listed take integer indices only).
    """

    controller: Controller
    params: Any
    library_hash: str | None = None
    name: str = "controller"
    initial_state: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    library_path: str | None = None
    element_names: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)


__all__ = ["CONTROL_DT", "STEP_TIME", "CAUSES", "CAUSE_NONE", "CAUSE_FALL", "CAUSE_NAN", "CAUSE_JOINT_LIMIT",
           "FailureRule", "Obs", "ControlInfo", "Controller", "ControllerSpec"]
