"""The walking controller behind the controller interface (hzd_jax/interface.py).

    spec = make_walking_spec(m, library_path)      # a lab ControllerSpec
    state = spec.controller.init(spec.params, obs)
    ctrl, state, info = spec.controller.step(spec.params, state, obs)

Obs carries the joystick command; here it becomes Params.command. The gait
library is bound into the controller (constants under jit, not batched with params).
ControlInfo.tracking_error is y = y^a - y^d (9,), ControlInfo.phase is tau, ControlInfo.extra the
controller's Info (recorded by `hzd walk` for its plots).

A rollout starts on the left stance leg at tau = 0 from the initial state of the library
gait nearest to the first command (`spec.initial_state(command)`, the gait file's x0),
with v_bar_{k-1} = the first command clipped to the library's box (as `hzd walk` does).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from ..interface import ControlInfo, ControllerSpec
from ..model import spec as mspec
from .controller import ELEMENT_NAMES, Params, WalkingController
from .gaits import clip_to_grid, load_gaits
from .nominal import NominalModel


@dataclasses.dataclass(frozen=True, eq=False)
class LabWalkingController:
    """WalkingController + a bound GaitLibrary with the lab's init/step signature."""

    walking: WalkingController
    library: object
    output_names: tuple = mspec.OUTPUT_NAMES

    def init(self, params: Params, obs):
        v_last = clip_to_grid(self.library, jnp.asarray(obs.command, params.kp.dtype))  # as `hzd walk --start gait`
        return self.walking.init(params, obs, v_last=v_last)

    def step(self, params: Params, state, obs):
        p = params.replace(command=jnp.asarray(obs.command, params.kp.dtype))
        ctrl, state, info = self.walking.step(p, state, obs, self.library)
        return ctrl, state, ControlInfo(tracking_error=info.y, phase=jnp.clip(info.tau, 0.0, 1.0),
                                        impact=info.impact, extra=info)


def make_walking_spec(m, library_path, model_hash: str | None = None, dtype=jnp.float32):
    """A ControllerSpec of the Sec. IV controller for nominal model m (mujoco.MjModel) and a library file."""
    import hashlib
    from pathlib import Path

    import numpy as np

    from .gaits import nearest_x0

    data = Path(library_path).read_bytes()  # hash what is loaded (files may be rewritten in place)
    digest = hashlib.sha256(data).hexdigest()
    lib, x0s = load_gaits(library_path, model_hash, dtype)
    if hashlib.sha256(Path(library_path).read_bytes()).hexdigest() != digest:
        raise ValueError(f"{library_path}: the file changed while it was read; try again")
    nm = NominalModel.from_mjmodel(m)
    ctl = LabWalkingController(WalkingController(nm, lib.step_time), lib)
    nq = m.nq

    def initial_state(command):
        """(qpos (23,), qvel (22,)) of the library gait nearest to command (2,): its x0, left stance."""
        x0 = nearest_x0(lib, x0s, float(command[0]), float(command[1]))
        q = np.array(x0[:nq], float)
        q[3:7] /= np.linalg.norm(q[3:7])
        return q, np.array(x0[nq:], float)

    return ControllerSpec(controller=ctl, params=Params.default(nm, dtype=dtype), library_hash=digest,
                          name="walking", initial_state=initial_state, library_path=str(library_path),
                          element_names=ELEMENT_NAMES)


__all__ = ["LabWalkingController", "make_walking_spec"]
