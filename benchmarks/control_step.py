"""Speed of one control step of the Sec. IV controller on this machine (jitted, float32).

    python -m benchmarks.control_step [--gait PATH] [--batch 1024] [--reps 200] [--out FILE]

Measures: compile time (lower().compile()) and run time per call for one robot, as
WalkingController.step (all inputs pytrees) and as RealtimeStep (fixed gains and library, flat state);
the same for jit(vmap(step)) over a batch (cost per robot = time / batch); and,
for the record of the design choice in control/nominal.py, the kinematics of the
step done two ways: jax.jacfwd of the scalar tree code vs the geometric assembly
used by the controller. Results JSON in runs/benchmarks/ (docs/benchmarks.md: python3 -m benchmarks.summarize).
"""

from __future__ import annotations

import argparse
import datetime

from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def main(argv=None) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from benchmarks._common import environment, time_jit, write
    from hzd_jax.control.controller import Obs, Params, WalkingController
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.gaitlib.library import GaitLibrary
    from hzd_jax.gaitlib.record import COEF_SHAPES
    from hzd_jax.model import assets
    from hzd_jax.model.tree import JaxOps, forward_kinematics, qpos_rate_map, site_pose

    ap = argparse.ArgumentParser()
    ap.add_argument("--gait", help="gait or library file (default: random coefficients; speed does not depend on values)")
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--blocks", type=int, default=5, help="one-robot timings: best of this many blocks of --reps calls")
    ap.add_argument("--skip-alternatives", action="store_true")
    ap.add_argument("--out")
    a = ap.parse_args(argv)

    m = assets.load_model("flat")
    nm = NominalModel.from_mjmodel(m)
    if a.gait:
        lib, _ = load_gaits(a.gait, assets.file_hash())
    else:
        rng = np.random.default_rng(0)  # N(0, 0.01^2) coefficients: a timing input, not a gait
        lib = GaitLibrary({k: jnp.asarray(rng.normal(0, 0.01, (2, 2) + s), jnp.float32) for k, s in COEF_SHAPES.items()},
                          (0.0, 0.1), (0.0, 0.1), 0.4)
    ctl = WalkingController(nm, lib.step_time)
    p = Params.default(nm)
    f32 = jnp.float32
    obs = Obs(jnp.asarray(m.key("stand").qpos, f32), jnp.zeros(m.nv, f32), jnp.asarray(0.1, f32), jnp.zeros(2, f32))
    cs = ctl.init(p, obs)
    res = {"benchmark": "control_step", "environment": environment(), "gait": a.gait}
    res["one_robot"] = time_jit(ctl.step, (p, cs, obs, lib), a.reps, a.blocks)
    print("one robot:", res["one_robot"], flush=True)
    # the same step for a fixed controller: gains and library compiled in, state as one flat vector
    # (hzd_jax/control/realtime.py); arguments 5 leaves instead of 35, results 2 instead of 24
    from hzd_jax.control.realtime import RealtimeStep

    rt = RealtimeStep(ctl, p, lib)
    rargs = (rt.init(obs.qpos, obs.qvel, obs.time), obs.qpos, obs.qvel, obs.time, p.command)
    res["one_robot_realtime"] = time_jit(lambda *x: rt(*x), rargs, a.reps, a.blocks)
    res["one_robot_realtime"]["speedup_vs_one_robot"] = res["one_robot"]["run_us"] / res["one_robot_realtime"]["run_us"]
    print("one robot, RealtimeStep:", res["one_robot_realtime"], flush=True)

    B = a.batch
    bt = lambda x: jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (B,) + v.shape), x)  # noqa: E731
    vstep = jax.vmap(ctl.step, in_axes=(0, 0, 0, None))
    r = time_jit(vstep, (bt(p), bt(cs), bt(obs), lib), max(a.reps // 20, 5))
    r["per_robot_us"] = r["run_us"] / B
    r["batch"] = B
    res["batch"] = r
    print(f"batch {B}:", r, flush=True)

    if not a.skip_alternatives:
        q = obs.qpos
        res["kinematics_geometric"] = time_jit(lambda q: nm.kinematics_both(q), (q,), a.reps)
        tree = nm.tree

        def fused(q):  # the same quantities as scalar tree code, for jax.jacfwd
            fk = forward_kinematics(tree, JaxOps, q)
            out = [nm.kinematics_both(q)[0].y]
            for s in ("left", "right"):
                out.append(site_pose(tree, JaxOps, fk, f"{s}_sole")[0])
            return jnp.concatenate(out)

        res["kinematics_jacfwd_tree"] = time_jit(lambda q: jax.jacfwd(fused)(q) @ qpos_rate_map(JaxOps, q, tree.nv), (q,), a.reps)
        res["mass_matrix_composite"] = time_jit(nm.mass_matrix, (q,), a.reps)
        from hzd_jax.model.tree import rnea

        z = jnp.zeros(tree.nv, f32)
        res["mass_matrix_jacfwd_rnea"] = time_jit(lambda q: jax.jacfwd(lambda acc: rnea(tree, JaxOps, q, z, acc, gravity=False))(z), (q,), a.reps)
        res["bias_rnea"] = time_jit(nm.bias, (q, obs.qvel), a.reps)
        for k in ("kinematics_geometric", "kinematics_jacfwd_tree", "mass_matrix_composite", "mass_matrix_jacfwd_rnea", "bias_rnea"):
            print(k, res[k], flush=True)
    day = datetime.date.today().isoformat()
    out = a.out or f"runs/benchmarks/control_step_cpu_{day}.json"
    write(res, out)
    print("wrote", out)
    return res


if __name__ == "__main__":
    main()
