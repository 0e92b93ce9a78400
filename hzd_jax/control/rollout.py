"""Walking rollouts: the controller at 1 kHz, physics at the plant's timestep.

    run = make_mjx_rollout(controller, n_sub, n_steps, record_every)
    (dx, cs), rec = jax.jit(run)(mx, dx, params, cs, lib, schedule)      # MJX, vmappable
    rec = rollout_mujoco(controller, m, d, params, cs, lib, schedule, n_steps)  # MuJoCo C, one robot

The plant (mx / m) and the controller's nominal model are separate inputs, so a
perturbed plant can be driven by a controller that keeps its nominal model.
The commanded velocity follows a piecewise-constant Schedule.
Pure functions (no jit here: callers jit and vmap).
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from .controller import Obs, _pytree

#: A robot counts as fallen when its pelvis is below this height [m] (or a state is not finite).
FALL_HEIGHT = 0.6


@_pytree
class Schedule:
    """Piecewise-constant velocity command.

    times: (K,) start time of each segment [s], increasing, times[0] <= 0
    commands: (K, 2) commanded (vx, vy) of each segment [m/s]
    """

    times: jax.Array
    commands: jax.Array

    def at(self, t):
        """Command (2,) at time t."""
        i = jnp.clip(jnp.sum(self.times <= t) - 1, 0, self.times.shape[0] - 1)
        return self.commands[i]

    @classmethod
    def constant(cls, vx, vy, dtype=jnp.float32) -> "Schedule":
        return cls(jnp.zeros(1, dtype), jnp.asarray([[vx, vy]], dtype))


def load_schedule(path: str | Path, dtype=jnp.float32) -> Schedule:
    """Read a JSON schedule {"segments": [{"t": s, "vx": m/s, "vy": m/s}, ...]} (t increasing, first t = 0)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"schedule file not found: {path}")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not JSON: {e}") from e
    seg = doc.get("segments") if isinstance(doc, dict) else None
    if not isinstance(seg, list) or not seg:
        raise ValueError(f"{path}: key 'segments' must be a non-empty list of {{t, vx, vy}}")
    ts, cs = [], []
    for i, s in enumerate(seg):
        for k in ("t", "vx", "vy"):
            if not isinstance(s, dict) or not isinstance(s.get(k), (int, float)):
                raise ValueError(f"{path}: segments[{i}].{k} must be a number")
        ts.append(float(s["t"]))
        cs.append((float(s["vx"]), float(s["vy"])))
    if ts[0] != 0.0:
        raise ValueError(f"{path}: segments[0].t must be 0, got {ts[0]}")
    if any(b <= a for a, b in zip(ts, ts[1:])):
        raise ValueError(f"{path}: segments[*].t must increase, got {ts}")
    return Schedule(jnp.asarray(ts, dtype), jnp.asarray(cs, dtype))


@_pytree
class Record:
    """What a rollout keeps per recorded control step (leading axis: time).

    t: [s]; qpos (23,), qvel (22,); ctrl (10,) applied motor torque [N m]; info: controller Info;
    command (2,) [m/s]; alive: bool (no fall and finite so far)
    """

    t: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array
    info: object
    command: jax.Array
    alive: jax.Array


def make_mjx_rollout(controller, n_sub: int, n_steps: int, record_every: int = 1):
    """A pure function (mx, dx, params, cs, lib, schedule) -> ((dx, cs, alive), Record).

    n_sub physics steps per control step; n_steps control steps (a multiple of record_every);
    every record_every-th control step is recorded.
    """
    from mujoco import mjx

    if n_steps % record_every:
        raise ValueError(f"n_steps {n_steps} is not a multiple of record_every {record_every}")
    dt = controller.control_dt

    def run(mx, dx, params, cs, lib, schedule):
        dtype = dx.qpos.dtype

        def control_step(carry, k):
            dx, cs, alive = carry
            t = k.astype(dtype) * jnp.asarray(dt, dtype)
            cmd = schedule.at(t)
            obs = Obs(qpos=dx.qpos, qvel=dx.qvel, time=t)
            ctrl, cs, info = controller.step(params.replace(command=cmd), cs, obs, lib)
            dx = dx.replace(ctrl=ctrl)
            dx = jax.lax.fori_loop(0, n_sub, lambda _, d: mjx.step(mx, d), dx)
            ok = jnp.all(jnp.isfinite(dx.qpos)) & jnp.all(jnp.isfinite(dx.qvel)) & (dx.qpos[2] > FALL_HEIGHT)
            alive = alive & ok
            rec = Record(t=t, qpos=dx.qpos, qvel=dx.qvel, ctrl=ctrl, info=info, command=cmd, alive=alive)
            return (dx, cs, alive), rec

        def chunk(carry, k0):
            ks = k0 + jnp.arange(record_every)
            carry, recs = jax.lax.scan(control_step, carry, ks)
            return carry, jax.tree_util.tree_map(lambda a: a[-1], recs)

        k0s = jnp.arange(0, n_steps, record_every)
        return jax.lax.scan(chunk, (dx, cs, jnp.asarray(True)), k0s)

    return run


def rollout_mujoco(controller, m, d, params, cs, lib, schedule: Schedule, n_steps: int, step_fn=None):
    """One robot in MuJoCo C with the controller jitted (float32). Stops at a fall.

    Returns a Record of NumPy arrays (one row per control step run).
    step_fn: a jitted controller.step to reuse (default: jit it here).
    """
    import mujoco

    step = step_fn or jax.jit(controller.step)
    n_sub = int(round(controller.control_dt / m.opt.timestep))
    dtype = params.kp.dtype
    rows = []
    alive = True
    for k in range(n_steps):
        t = k * controller.control_dt
        cmd = schedule.at(jnp.asarray(t, dtype))
        obs = Obs(qpos=jnp.asarray(d.qpos, dtype), qvel=jnp.asarray(d.qvel, dtype), time=jnp.asarray(t, dtype))
        ctrl, cs, info = step(params.replace(command=cmd), cs, obs, lib)
        d.ctrl[:] = np.asarray(ctrl, float)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        ok = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and d.qpos[2] > FALL_HEIGHT)
        alive = alive and ok
        rows.append((t, d.qpos.copy(), d.qvel.copy(), np.asarray(ctrl), jax.tree_util.tree_map(np.asarray, info),
                     np.asarray(cmd), alive))
        if not alive:
            break
    t, qp, qv, u, info, cmd, al = zip(*rows)
    info = jax.tree_util.tree_map(lambda *a: np.stack(a), *info)
    return Record(t=np.asarray(t), qpos=np.stack(qp), qvel=np.stack(qv), ctrl=np.stack(u), info=info,
                  command=np.stack(cmd), alive=np.asarray(al))


__all__ = ["Schedule", "load_schedule", "Record", "make_mjx_rollout", "rollout_mujoco", "FALL_HEIGHT"]
