"""One robot's control step packed for a real-time loop (fixed gains and gait library).

`WalkingController.step` takes its gains, state, measurement and library as pytrees, so that the lab
can vmap it over robots that differ in all of them. Each call then passes 35 argument leaves and
returns 24 (the state and the Info diagnostics), and on a CPU XLA's per-call cost grows with the number
of leaves (a jitted no-op with the same arguments: ~1 us per input, ~2.7 us per output; docs/results.md). A robot on
hardware runs one controller with fixed gains and one library and needs only the torque and the next
state. `RealtimeStep` compiles exactly that: gains and library are constants of the compiled program,
the state travels as one flat float32 vector, and a call takes (state, qpos, qvel, time, command) and
returns (ctrl, state). The computation is `WalkingController.step`'s; tests/test_control.py checks the
two agree.

    rt = RealtimeStep(controller, params, lib)
    s = rt.init(qpos, qvel, time, v_last=(0.0, 0.0))
    ctrl, s = rt(s, qpos, qvel, time, command)      # jitted; compiles once
    rt.state(s)                                     # the CtrlState, for logging
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from .controller import CtrlState, Obs, Params, WalkingController


class RealtimeStep:
    """`controller.step` for one robot with `params` and `lib` fixed (compiled in as constants).

    The state is `CtrlState` flattened into one float32 vector (bool and int32 fields are cast and cast
    back; n_steps stays exact below 2**24 steps). Params.command is replaced by the call's `command`.
    """

    def __init__(self, controller: WalkingController, params: Params, lib):
        self.controller = controller
        self.params = params
        self.lib = lib
        dt = params.kp.dtype
        tree = controller.nominal.tree
        zero = Obs(jnp.zeros(tree.nq, dt), jnp.zeros(tree.nv, dt), jnp.zeros((), dt), params.command)
        _, self._unravel = ravel_pytree(controller.init(params, zero))
        self._dtype = dt

        def step(flat, qpos, qvel, time, command):
            p = params.replace(command=command)
            ctrl, cs, _ = controller.step(p, self._unravel(flat), Obs(qpos, qvel, time, command), lib)
            return ctrl, ravel_pytree(cs)[0]

        self._step = jax.jit(step)

    def init(self, qpos, qvel, time, v_last=None, stance_right=False, command=None) -> jax.Array:
        """Flat state of `controller.init` at this measurement (command: the first step's; default params')."""
        dt = self._dtype
        p = self.params if command is None else self.params.replace(command=jnp.asarray(command, dt))
        obs = Obs(jnp.asarray(qpos, dt), jnp.asarray(qvel, dt), jnp.asarray(time, dt), p.command)
        return ravel_pytree(self.controller.init(p, obs, stance_right=stance_right, v_last=v_last))[0]

    def __call__(self, state, qpos, qvel, time, command):
        """(motor ctrl (10,), next flat state) for one control period."""
        return self._step(state, qpos, qvel, time, command)

    def state(self, flat) -> CtrlState:
        """The CtrlState a flat state vector holds."""
        return self._unravel(flat)

    def lower(self, state, qpos, qvel, time, command):
        """The jitted step lowered at these arguments (for .compile() and cost inspection)."""
        return self._step.lower(state, qpos, qvel, time, command)


__all__ = ["RealtimeStep"]
