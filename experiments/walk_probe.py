"""Record one MuJoCo C walking run (library, command schedule, Params overrides) to an .npz for analysis.

    python -m experiments.walk_probe --vx 1.0 --vy 0 --seconds 5 --set '{"fp_kp": [0.1, 0.15]}' --out /tmp/run.npz

Saves t, qpos, qvel, ctrl, command, alive and every controller Info field, plus per-step contact data
(swing/stance foot contact forces) and the summary (hzd walk metrics) as JSON in the same npz.
Several runs in one process (one compile): --set accepts a JSON list of override dicts; outputs are
suffixed _0, _1, ...
"""

from __future__ import annotations

import argparse
import json

from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def main(argv=None):
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from hzd_jax.control.controller import Obs, Params, WalkingController
    from hzd_jax.control.gaits import clip_to_grid, load_gaits, nearest_x0
    from hzd_jax.control.metrics import summarize
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.control.rollout import Schedule, rollout_mujoco
    from hzd_jax.model import assets

    ap = argparse.ArgumentParser()
    ap.add_argument("--library", default="gaits/cassie_library.npz")
    ap.add_argument("--schedule", default="[[0, 1.0, 0.0]]", help="JSON [[t, vx, vy], ...]")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--set", default="{}", help="JSON dict (or list of dicts) of Params overrides")
    ap.add_argument("--out", default="/tmp/walk_probe")
    a = ap.parse_args(argv)
    m = assets.load_model("flat")
    lib, x0s = load_gaits(a.library, assets.file_hash())
    nm = NominalModel.from_mjmodel(m)
    ctl = WalkingController(nm, lib.step_time)
    f32 = jnp.float32
    segs = json.loads(a.schedule)
    sched = Schedule(jnp.asarray([s[0] for s in segs], f32), jnp.asarray([[s[1], s[2]] for s in segs], f32))
    v0 = np.asarray(segs[0][1:], float)
    sets = json.loads(a.set)
    sets = sets if isinstance(sets, list) else [sets]
    step = jax.jit(ctl.step)
    for i, ov in enumerate(sets):
        p = Params.default(nm, command=v0).replace(**{k: jnp.asarray(v, f32) for k, v in ov.items() if not k.startswith("_")})
        d = mujoco.MjData(m)
        x0 = nearest_x0(lib, x0s, *v0)
        d.qpos[:], d.qvel[:] = x0[:m.nq], x0[m.nq:]
        mujoco.mj_forward(m, d)
        obs0 = Obs(jnp.asarray(d.qpos, f32), jnp.asarray(d.qvel, f32), jnp.zeros((), f32))
        cs = ctl.init(p, obs0, v_last=clip_to_grid(lib, v0))
        rec = rollout_mujoco(ctl, m, d, p, cs, lib, sched, int(round(a.seconds / ctl.control_dt)), step_fn=step)
        s = summarize(rec, ctl.control_dt, a.seconds)
        s["overrides"] = ov
        arrs = {k: np.asarray(getattr(rec, k)) for k in ("t", "qpos", "qvel", "ctrl", "command", "alive")}
        arrs.update({"info_" + k: np.asarray(v) for k, v in vars(rec.info).items()})
        out = f"{a.out}_{i}.npz" if len(sets) > 1 else f"{a.out}.npz"
        np.savez(out, summary=json.dumps(s, default=float), **arrs)
        imp = np.nonzero(rec.info.impact)[0]
        taus = [round(float(rec.info.tau[j - 1]), 2) for j in imp if j > 0]
        print(f"[{i}] {ov}: walked {s['seconds_walked']:.2f} s, {s['n_steps']} steps, verr {s['velocity_error']:.3f} "
              f"{np.round(s['velocity_error_xy_max'], 3).tolist()}, impact taus {taus[:40]}", flush=True)
    return 0


if __name__ == "__main__":
    main()
