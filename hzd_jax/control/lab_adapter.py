"""The walking controller behind the lab's controller interface (hzd_jax/lab/controller.py).

    spec = make_walking_spec(m, library_path)      # a lab ControllerSpec
    state = spec.controller.init(spec.params, obs)
    ctrl, state, info = spec.controller.step(spec.params, state, obs)

The lab's Obs carries the joystick command; here it becomes Params.command. The gait
library is bound into the controller (constants under jit, not batched with params).
ControlInfo.tracking_error is y = y^a - y^d (9,), ControlInfo.phase is tau.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from ..model import spec as mspec
from .controller import Obs, Params, WalkingController
from .gaits import load_gaits
from .nominal import NominalModel


@dataclasses.dataclass(frozen=True, eq=False)
class LabWalkingController:
    """WalkingController + a bound GaitLibrary with the lab's init/step signature."""

    walking: WalkingController
    library: object
    output_names: tuple = mspec.OUTPUT_NAMES

    def init(self, params: Params, obs):
        return self.walking.init(params, Obs(obs.qpos, obs.qvel, obs.time),
                                 v_last=jnp.zeros(2, params.kp.dtype))

    def step(self, params: Params, state, obs):
        from ..lab.controller import ControlInfo

        p = params.replace(command=jnp.asarray(obs.command, params.kp.dtype))
        ctrl, state, info = self.walking.step(p, state, Obs(obs.qpos, obs.qvel, obs.time), self.library)
        return ctrl, state, ControlInfo(tracking_error=info.y, phase=jnp.clip(info.tau, 0.0, 1.0))


def _scale(params: Params, kp_scale, kd_scale) -> Params:
    return params.replace(kp=params.kp * kp_scale, kd=params.kd * kd_scale)


def make_walking_spec(m, library_path, model_hash: str | None = None, dtype=jnp.float32):
    """A lab ControllerSpec of the Sec. IV controller for nominal model m (mujoco.MjModel)."""
    from ..lab.controller import ControllerSpec

    lib, _ = load_gaits(library_path, model_hash, dtype)
    nm = NominalModel.from_mjmodel(m)
    ctl = LabWalkingController(WalkingController(nm, lib.step_time), lib)
    import hashlib
    from pathlib import Path

    digest = hashlib.sha256(Path(library_path).read_bytes()).hexdigest()
    return ControllerSpec(controller=ctl, params=Params.default(nm, dtype=dtype), scale_gains=_scale,
                          library_hash=digest, name="walking")


__all__ = ["LabWalkingController", "make_walking_spec"]
