"""Physics step rate of the Cassie model: MuJoCo C (one thread) vs MJX at several batch sizes.

    python -m benchmarks.step_rate [--batches 1 64] [--steps 1000] [--out FILE]

The robot stands on flat ground with the keyframe's static motor torques; MJX
runs jit(vmap(scan(mjx.step))). Compile time is measured apart from run time
(lower().compile(), then block_until_ready). All numbers in one run, so their
ratios are comparable.
"""

from __future__ import annotations

import argparse
import time

from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def mujoco_c_rate(m, steps: int) -> float:
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return steps / (time.perf_counter() - t0)


def mjx_rate(m, batch: int, steps: int) -> dict:
    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    mx = mjx.put_model(m)
    dx = mjx.put_data(m, d)
    # small random perturbation per robot so lanes differ: N(0, 1 mm) on the base position
    noise = 1e-3 * jax.random.normal(jax.random.PRNGKey(0), (batch, 3))
    dxb = jax.vmap(lambda n: dx.replace(qpos=dx.qpos.at[:3].add(n)))(noise)

    def rollout(dx):
        return jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), dx, None, length=steps)[0]

    fn = jax.jit(jax.vmap(rollout))
    t0 = time.perf_counter()
    compiled = fn.lower(dxb).compile()
    t1 = time.perf_counter()
    out = jax.block_until_ready(compiled(dxb))
    t2 = time.perf_counter()
    nan = int((~jnp.isfinite(out.qpos).all(axis=1)).sum())
    return {"batch": batch, "steps": steps, "compile_s": t1 - t0, "run_s": t2 - t1,
            "steps_per_s": batch * steps / (t2 - t1), "nan_rollouts": nan}


def main() -> None:
    from benchmarks._common import environment, write
    from hzd_jax.model import assets

    p = argparse.ArgumentParser()
    p.add_argument("--batches", type=int, nargs="+", default=[1, 64])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    import jax

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    m = assets.load_model("flat")
    res = {"benchmark": "step_rate", "model_hash": assets.file_hash(), "timestep": m.opt.timestep,
           "solver": {"iterations": int(m.opt.iterations), "ls_iterations": int(m.opt.ls_iterations)},
           "env": environment()}
    res["mujoco_c_steps_per_s"] = mujoco_c_rate(m, 20000)
    res["mjx"] = [mjx_rate(m, b, a.steps) for b in a.batches]
    for r in res["mjx"]:
        r["vs_mujoco_c"] = r["steps_per_s"] / res["mujoco_c_steps_per_s"]
    out = a.out or f"runs/benchmarks/step_rate_{jax.default_backend()}_{res['env']['date'][:10]}.json"
    write(res, out)
    print(f"MuJoCo C: {res['mujoco_c_steps_per_s']:.0f} steps/s")
    for r in res["mjx"]:
        print(f"MJX batch {r['batch']}: {r['steps_per_s']:.0f} steps/s (compile {r['compile_s']:.1f} s, NaN {r['nan_rollouts']})")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
