"""Closed-loop throughput of the walking controller (paper Sec. IV) in MJX vs physics alone.

    python3 -m benchmarks.walking_throughput [--gait GAIT] [--batches 1024 4096 16384] [--seconds 0.25]
        [--scene flat|plane|rough|step] [--out FILE]

A batch of robots starts from the gait's initial state with per-robot commands (vx U(-0.1, 0.1)
around the gait's speed) and runs the rollout engine `hzd_jax.sim.engine.make_rollout` (controller every
2nd physics step: step machine, outputs, QR inverse dynamics, PD, regulators; sensing, failure
checks and running metrics as in a sweep); physics alone is
lax.scan of mjx.step with the gait's first nominal torques held, on the same batch, in the same
process. --scene: the flat scene (default) or a lab scene structure (hzd_jax.lab.plant.scene_model; 'rough' with a
3 cm, 1 m heightfield shared by the batch). Robot-steps per second count physics steps (2 kHz). Compile time is apart from run time
(lower().compile(), then block_until_ready). Runs from the repository root without casadi.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


#: The terrain of `--scene rough` (every robot on it): amplitude [m], wavelength [m], seed.
ROUGH = (0.03, 1.0, 0)


def scene(name: str):
    """The nominal MjModel of a scene: 'flat' (hzd_jax.model.assets) or a lab scene structure, 'rough'
    with the ROUGH terrain."""
    from hzd_jax.model import assets

    if name == "flat":
        return assets.load_model("flat")
    from hzd_jax.lab import config, plant

    m = plant.scene_model(name)
    if name == "rough":
        p = {k: s.default for k, s in config.PARAMS.items()}
        p.update({"terrain.kind": "rough", "terrain.amplitude": ROUGH[0], "terrain.wavelength": ROUGH[1],
                  "terrain.seed": ROUGH[2]})
        for f, v in plant.randomize(m, name, [p]).items():
            getattr(m, f)[...] = v[0]
    return m


def measure(gait: str, batch: int, seconds: float, scene_name: str = "flat", physics_alone: bool = True) -> dict:
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    from hzd_jax.control.lab_adapter import make_walking_spec
    from hzd_jax.interface import CONTROL_DT
    from hzd_jax.model import assets
    from hzd_jax.sim import engine as eng

    m = scene(scene_name)
    sp = make_walking_spec(m, gait, model_hash=assets.file_hash())
    lib = sp.controller.library
    v0 = np.array([lib.vx_axis[0], lib.vy_axis[0]])
    q0, qd0 = sp.initial_state(v0)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q0, qd0
    mujoco.mj_forward(m, d)
    f32 = jnp.float32
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    key = jax.random.PRNGKey(0)
    cmd = jnp.asarray(v0, f32) + jnp.stack([jax.random.uniform(key, (batch,), f32, -0.1, 0.1),  # U(-0.1, 0.1) m/s on vx
                                            jnp.zeros(batch, f32)], axis=1)
    ids = eng.scene_ids(m)
    n_steps = int(round(seconds / CONTROL_DT))
    n_sub = int(round(CONTROL_DT / m.opt.timestep))
    setup = eng.make_setup(m, ids, n_steps * CONTROL_DT, 1.0 / (n_steps * CONTROL_DT), record=False)
    mass = float(m.body_mass[ids.robot_bodies].sum())
    robot1 = eng.robot_inputs(sp.params, v0, mass)
    robot = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), robot1)
    robot = dataclasses.replace(robot, commands=cmd[:, None, :])
    dxb = jax.vmap(lambda _: dx)(jnp.arange(batch))
    run = jax.vmap(eng.make_rollout(m, setup, sp.controller), in_axes=(None, 0, 0))
    t0 = time.perf_counter()
    comp = jax.jit(run).lower(mx, dxb, robot).compile()
    t1 = time.perf_counter()
    met, _ = jax.block_until_ready(comp(mx, dxb, robot))
    alive = met.alive
    t2 = time.perf_counter()
    u0 = jnp.asarray(lib.coefs["u"][0, 0, 0, :, 0], f32)

    def physics(dx):
        dx = dx.replace(ctrl=u0)
        return jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), dx, None, length=n_steps * n_sub)[0]

    steps = batch * n_steps * n_sub
    out = {"batch": batch, "scene": scene_name, "physics_steps_per_robot": n_steps * n_sub,
           "closed_loop_steps_per_s": steps / (t2 - t1), "closed_loop_compile_s": t1 - t0,
           "alive_at_end": float(np.mean(np.asarray(alive)))}
    if physics_alone:
        t3 = time.perf_counter()
        pcomp = jax.jit(jax.vmap(physics)).lower(dxb).compile()
        t4 = time.perf_counter()
        jax.block_until_ready(pcomp(dxb))
        t5 = time.perf_counter()
        out.update(physics_alone_steps_per_s=steps / (t5 - t4), physics_compile_s=t4 - t3)
        out["ratio_closed_loop_to_physics"] = out["closed_loop_steps_per_s"] / out["physics_alone_steps_per_s"]
    try:
        st = jax.devices()[0].memory_stats() or {}
        out["device_peak_mb"] = st.get("peak_bytes_in_use", 0) / 2**20
    except Exception:
        pass
    if jax.default_backend() == "cpu":
        import resource

        out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # process peak so far
    return out


def main() -> None:
    import jax

    from benchmarks._common import environment, write

    p = argparse.ArgumentParser()
    p.add_argument("--gait", default="gaits/single/gait_vx+0.50_vy+0.00.npz")
    p.add_argument("--batches", type=int, nargs="+", default=None)
    p.add_argument("--seconds", type=float, default=0.25)
    p.add_argument("--scene", default="flat", choices=("flat", "plane", "rough", "step"))
    p.add_argument("--out", default=None)
    a = p.parse_args()
    batches = a.batches or ([1024, 4096, 16384] if jax.default_backend() == "gpu" else [1, 16, 64])
    res = {"benchmark": "walking_throughput", "gait": a.gait, "scene": a.scene, "env": environment(), "results": []}
    tag = "" if a.scene == "flat" else f"_{a.scene}"
    out = a.out or f"runs/benchmarks/walking_throughput{tag}_{jax.default_backend()}_{res['env']['date'][:10]}.json"
    for b in batches:  # written after every batch, so a run cut short keeps what it measured
        r = measure(a.gait, b, a.seconds, a.scene)
        res["results"].append(r)
        print(r, flush=True)
        write(res, out)
    print("wrote", out)


if __name__ == "__main__":
    main()
