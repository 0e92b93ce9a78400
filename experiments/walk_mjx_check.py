"""Cross-check: the same controller and start in MJX (float32, lax.scan) and in MuJoCo C.

    python -m experiments.walk_mjx_check GAIT [--vx VX] [--seconds S]

Prints the pelvis-position difference between the engines over time, both survival
times, the compile time and the MJX run time.
"""

from __future__ import annotations

import argparse
import json
import time

from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def main(argv=None):
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from hzd_jax.control.controller import Obs, Params, WalkingController
    from hzd_jax.control.gaits import load_gaits, nearest_x0
    from hzd_jax.control.metrics import summarize
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.control.rollout import Schedule, make_mjx_rollout, rollout_mujoco
    from hzd_jax.model import assets

    ap = argparse.ArgumentParser()
    ap.add_argument("gait")
    ap.add_argument("--vx", type=float, default=0.5)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--foot-gains", type=float, nargs=2, metavar=("KP", "KD"),
                    help="swing-foot-pitch gains instead of the paper's 25, 2")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    m = assets.load_model("flat")
    lib, x0s = load_gaits(a.gait, assets.file_hash())
    nm = NominalModel.from_mjmodel(m)
    ctl = WalkingController(nm, lib.step_time)
    f32 = jnp.float32
    p = Params.default(nm, command=(a.vx, 0.0))
    if a.foot_gains:
        p = p.replace(kp=p.kp.at[8].set(a.foot_gains[0]), kd=p.kd.at[8].set(a.foot_gains[1]))
    sched = Schedule.constant(a.vx, 0.0)
    x0 = nearest_x0(lib, x0s, a.vx, 0.0)
    n = int(round(a.seconds / ctl.control_dt))

    def start():
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = x0[:m.nq], x0[m.nq:]
        mujoco.mj_forward(m, d)
        obs0 = Obs(jnp.asarray(d.qpos, f32), jnp.asarray(d.qvel, f32), jnp.zeros((), f32))
        return d, ctl.init(p, obs0, v_last=np.array([a.vx, 0.0]))

    d, cs = start()
    mx, dx = mjx.put_model(m), mjx.put_data(m, d)
    t0 = time.perf_counter()
    run = jax.jit(make_mjx_rollout(ctl, 2, n)).lower(mx, dx, p, cs, lib, sched).compile()
    t1 = time.perf_counter()
    _, rj = jax.block_until_ready(run(mx, dx, p, cs, lib, sched))
    t2 = time.perf_counter()
    rj = jax.tree_util.tree_map(np.asarray, rj)
    d, cs = start()
    rc = rollout_mujoco(ctl, m, d, p, cs, lib, sched, n)
    sj, sc = summarize(rj, ctl.control_dt, a.seconds), summarize(rc, ctl.control_dt, a.seconds)
    k = min(len(rc.t), len(rj.t))
    diff = np.linalg.norm(rj.qpos[:k, :3] - rc.qpos[:k, :3], axis=1)
    res = {"mjx_compile_s": t1 - t0, "mjx_run_s": t2 - t1, "seconds": a.seconds,
           "mjx_seconds_walked": sj["seconds_walked"], "mujoco_seconds_walked": sc["seconds_walked"],
           "foot_gains": a.foot_gains, "vx": a.vx,
           "mjx_summary": {k: v for k, v in sj.items() if k != "step_velocities"},
           "mujoco_summary": {k: v for k, v in sc.items() if k != "step_velocities"},
           "pelvis_diff_m": {f"{t:.1f}s": float(diff[min(int(t / ctl.control_dt), k - 1)]) for t in (0.1, 0.2, 0.4, 0.8, 1.2, 1.6, 2.0, 5.0, 10.0, 20.0) if t <= a.seconds},
           "impacts_mjx": [float(x) for x in rj.t[np.asarray(rj.info.impact, bool)][:8]],
           "impacts_mujoco": [float(x) for x in rc.t[np.asarray(rc.info.impact, bool)][:8]]}
    print(json.dumps(res, indent=1))
    if a.out:
        from benchmarks._common import write

        write(res, a.out)
    return res


if __name__ == "__main__":
    main()
