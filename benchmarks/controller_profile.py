"""Where the time of one batched control step goes: its parts timed separately, and a kernel trace.

    python3 -m benchmarks.controller_profile [--batch 16384] [--reps 20] [--trace] [--out FILE]

Parts (each jit(vmap(.)) over the batch, at random states near the standing keyframe): the nominal
model (kinematics of both stance sides + D qdd + H, as the step computes them), the gait (library interpolation + desired outputs
with the foot-placement offset), eq. 20's feedforward (one QR of the augmented matrix), the PD (manifold Jacobian by structured
elimination + the minimum-norm solve by Gauss-Jordan), the whole step, and one mjx.step of the plant for scale. --trace also runs the
whole step under jax.profiler with a Perfetto trace and sums device-kernel time by kernel name
(needs CUPTI; on CPU it lists XLA thunks). Results JSON in runs/benchmarks/ (docs/benchmarks.md: python3 -m benchmarks.summarize).
"""

from __future__ import annotations

import argparse
import collections
import datetime
import glob
import gzip
import json
import os
import tempfile

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def _kernel_table(trace_dir, top=40):
    files = glob.glob(os.path.join(trace_dir, "**", "*.json.gz"), recursive=True)
    if not files:
        return None
    with gzip.open(files[0], "rt") as f:
        doc = json.load(f)
    ev = doc["traceEvents"] if isinstance(doc, dict) else doc
    pid_name = {e["pid"]: e.get("args", {}).get("name", "") for e in ev if e.get("ph") == "M" and e.get("name") == "process_name"}
    tot = collections.Counter()
    cnt = collections.Counter()
    for e in ev:
        if e.get("ph") != "X" or "dur" not in e:
            continue
        pn = pid_name.get(e.get("pid"), "")
        if "/device:GPU" not in pn and "GPU" not in pn:
            continue
        tot[e["name"]] += e["dur"]
        cnt[e["name"]] += 1
    total = sum(tot.values())
    return {"total_us": total, "n_kernels": sum(cnt.values()),
            "top": [{"name": k[:160], "us": v, "count": cnt[k]} for k, v in tot.most_common(top)]}


def main(argv=None) -> dict:
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    from benchmarks._common import environment, time_jit, write
    from hzd_jax.control import inverse_dynamics as idyn
    from hzd_jax.control.controller import Obs, Params, WalkingController
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.model import assets

    ap = argparse.ArgumentParser()
    ap.add_argument("--library", default="gaits/cassie_library.npz")
    ap.add_argument("--batch", type=int, default=16384)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--trace", action="store_true")
    ap.add_argument("--out")
    a = ap.parse_args(argv)

    m = assets.load_model("flat")
    nm = NominalModel.from_mjmodel(m)
    lib, _ = load_gaits(a.library, assets.file_hash())
    ctl = WalkingController(nm, lib.step_time)
    f32 = jnp.float32
    B = a.batch
    rng = np.random.default_rng(0)
    q0 = np.asarray(m.key("stand").qpos)
    qs = np.repeat(q0[None], B, 0)
    qs[:, 7:] += rng.uniform(-0.1, 0.1, (B, 16))  # U(-0.1, 0.1) rad on the joints: a timing input
    vs = rng.normal(0, 0.5, (B, m.nv))  # N(0, 0.5^2)
    q, v = jnp.asarray(qs, f32), jnp.asarray(vs, f32)
    p1 = Params.default(nm)
    bt = lambda x: jax.tree_util.tree_map(lambda y: jnp.broadcast_to(y, (B,) + y.shape), x)  # noqa: E731
    params = bt(p1)
    obs = Obs(q, v, jnp.full(B, 0.1, f32), jnp.zeros((B, 2), f32))
    cs = jax.vmap(lambda p, o: ctl.init(p, o))(params, Obs(q, v, jnp.zeros(B, f32), jnp.zeros((B, 2), f32)))
    res = {"benchmark": "controller_profile", "environment": environment(), "batch": B, "library": a.library, "parts": {}}
    parts = res["parts"]

    def rec(name, fn, args):
        r = time_jit(fn, args, a.reps, blocks=3)
        parts[name] = {"compile_s": r["compile_s"], "ms": r["run_us"] / 1e3}
        print(name, parts[name], flush=True)

    def nominal(q, v, qdd):  # what the step evaluates: one frames pass, both sides' kinematics, D qdd + H
        fr = nm.frames(q)
        return (*nm.kinematics_both(q, fr), nm.inverse_dynamics(q, v, qdd, fr))

    qdd = jnp.asarray(rng.normal(0, 1.0, (B, m.nv)), f32)
    rec("nominal_model", jax.vmap(nominal), (q, v, qdd))
    kl, kr, rhs = jax.jit(jax.vmap(nominal))(q, v, qdd)
    Bm = nm.B(f32)
    rec("feedforward_qr", jax.vmap(lambda r, J: idyn.feedforward_rhs(r, Bm, J)), (rhs, kl.Jc))

    def pd(kin, e):
        Jm = ctl.manifold_output_jacobian(kin)
        return idyn.min_norm_solve(Jm, e)

    rec("pd_manifold_minnorm", jax.vmap(pd), (kl, jnp.asarray(rng.normal(0, 1, (B, 9)), f32)))

    def gait(vl, tau, delta):
        g, _ = lib.interpolate(vl[0], vl[1])
        yd = ctl.desired_outputs(g, False, tau, delta)
        return yd, g.curve("ddq", False, tau)[0], g.curve("p_xy", False, tau)[0], g.curve("v_xy", False, tau)[0]

    vl = jnp.asarray(rng.uniform(-0.3, 0.3, (B, 2)), f32)
    rec("gait_desired", jax.vmap(gait), (vl, jnp.asarray(rng.uniform(0, 1, B), f32), jnp.zeros((B, 2), f32)))
    vstep = jax.vmap(ctl.step, in_axes=(0, 0, 0, None))
    rec("step", vstep, (params, cs, obs, lib))
    mx = mjx.put_model(m)
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    dxb = jax.vmap(lambda _: mjx.put_data(m, d))(jnp.arange(B))
    rec("mjx_step", jax.vmap(lambda dx: mjx.step(mx, dx)), (dxb,))
    if a.trace:
        c = jax.jit(vstep).lower(params, cs, obs, lib).compile()
        jax.block_until_ready(c(params, cs, obs, lib))
        with tempfile.TemporaryDirectory() as td:
            with jax.profiler.trace(td, create_perfetto_trace=True):
                for _ in range(5):
                    r = c(params, cs, obs, lib)
                jax.block_until_ready(r)
            res["step_kernels_5_calls"] = _kernel_table(td)
        print(json.dumps(res["step_kernels_5_calls"], indent=1)[:6000], flush=True)
    day = datetime.date.today().isoformat()
    out = a.out or f"runs/benchmarks/controller_profile_{jax.default_backend()}_{day}.json"
    write(res, out)
    print("wrote", out)
    return res


if __name__ == "__main__":
    main()
