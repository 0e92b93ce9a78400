"""Diagnose walking failures by measurement (MuJoCo C physics, controller jitted once; gains are traced
so every variant below reuses one compilation).

    python -m experiments.walk_diagnose GAIT_OR_LIBRARY [--vx VX] [--vy VY] [--seconds S]

Prints, per variant (regulators on/off, gains scaled), the survival time, step count, the phase at
each impact, and the output errors just before the fall.
"""

from __future__ import annotations

import argparse

from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def main(argv=None):
    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from hzd_jax.control.controller import Obs, Params, WalkingController
    from hzd_jax.control.gaits import load_gaits, nearest_x0
    from hzd_jax.control.metrics import summarize
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.control.rollout import Schedule, rollout_mujoco
    from hzd_jax.model import assets, spec

    ap = argparse.ArgumentParser()
    ap.add_argument("gait")
    ap.add_argument("--vx", type=float, default=0.0)
    ap.add_argument("--vy", type=float, default=0.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--variants", default="all", help="names separated by ';'")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    m = assets.load_model("flat")
    lib, x0s = load_gaits(a.gait, assets.file_hash())
    nm = NominalModel.from_mjmodel(m)
    ctl = WalkingController(nm, lib.step_time)
    base = Params.default(nm, command=(a.vx, a.vy))
    f32 = jnp.float32
    z2 = jnp.zeros(2, f32)
    variants = {
        "paper defaults": base,
        "no regulators": base.replace(fp_kp=z2, fp_kd=z2, acc_kp=z2, acc_kv=z2, acc_ki=z2),
        "no foot placement": base.replace(fp_kp=z2, fp_kd=z2),
        "no acc regulator": base.replace(acc_kp=z2, acc_kv=z2, acc_ki=z2),
        "PD x2": base.replace(kp=2 * base.kp, kd=2 * base.kd),
        "PD x0.5": base.replace(kp=0.5 * base.kp, kd=0.5 * base.kd),
        "time-based impacts only": base.replace(impact_height=jnp.asarray(-1.0, f32)),
        "no torque limit": base.replace(torque_limit=100 * base.torque_limit, foot_moment_cap=jnp.asarray(0.0, f32)),
        "stance foot in PD, no moment cap": base.replace(stance_foot_pd=jnp.asarray(1.0, f32), foot_moment_cap=jnp.asarray(0.0, f32)),
        "no foot moment cap": base.replace(foot_moment_cap=jnp.asarray(0.0, f32)),
        "time-based, no regulators": base.replace(impact_height=jnp.asarray(-1.0, f32), fp_kp=z2, fp_kd=z2,
                                                  acc_kp=z2, acc_kv=z2, acc_ki=z2),
    }
    kp8 = base.kp.at[8].set(200.0)
    kd8 = base.kd.at[8].set(8.0)
    variants.update({
        "foot pitch gains 200/8": base.replace(kp=kp8, kd=kd8),
        "foot pitch gains 200/8, impact tau>=0.75": base.replace(kp=kp8, kd=kd8, impact_tau_min=jnp.asarray(0.75, f32)),
        "foot pitch gains 200/8, fp gains x3": base.replace(kp=kp8, kd=kd8, fp_kp=3 * base.fp_kp, fp_kd=3 * base.fp_kd),
        "foot pitch gains 200/8, fp gains x3, no acc reg": base.replace(kp=kp8, kd=kd8, fp_kp=3 * base.fp_kp,
                                                                        fp_kd=3 * base.fp_kd, acc_kp=z2, acc_kv=z2, acc_ki=z2),
        "foot pitch 200/8, tau>=0.75, no regulators": base.replace(kp=kp8, kd=kd8, impact_tau_min=jnp.asarray(0.75, f32),
                                                                   fp_kp=z2, fp_kd=z2, acc_kp=z2, acc_kv=z2, acc_ki=z2),
        "foot pitch 200/8, tau>=0.75, PD x2": base.replace(kp=2 * kp8, kd=2 * kd8, impact_tau_min=jnp.asarray(0.75, f32)),
        "foot pitch 200/8, tau>=0.75, fp gains x2": base.replace(kp=kp8, kd=kd8, impact_tau_min=jnp.asarray(0.75, f32),
                                                                 fp_kp=2 * base.fp_kp, fp_kd=2 * base.fp_kd),
        "impact tau>=0.75": base.replace(impact_tau_min=jnp.asarray(0.75, f32)),
        "fp gains x3": base.replace(fp_kp=3 * base.fp_kp, fp_kd=3 * base.fp_kd),
        "acc reg sign as printed (+)": base.replace(acc_kp=-base.acc_kp, acc_kv=-base.acc_kv, acc_ki=-base.acc_ki),
    })
    if a.variants != "all":
        variants = {k: v for k, v in variants.items() if k in a.variants.split(";")}
    step = jax.jit(ctl.step)
    x0 = nearest_x0(lib, x0s, a.vx, a.vy)
    sched = Schedule.constant(a.vx, a.vy)
    n = int(round(a.seconds / ctl.control_dt))
    for name, p in variants.items():
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = x0[:m.nq], x0[m.nq:]
        mujoco.mj_forward(m, d)
        obs0 = Obs(jnp.asarray(d.qpos, f32), jnp.asarray(d.qvel, f32), jnp.zeros((), f32))
        cs = ctl.init(p, obs0, v_last=np.asarray([a.vx, a.vy]))
        rec = rollout_mujoco(ctl, m, d, p, cs, lib, sched, n, step_fn=step)
        s = summarize(rec, ctl.control_dt, a.seconds)
        imp = np.nonzero(rec.info.impact)[0]
        taus = [float(rec.info.tau[i - 1]) for i in imp if i > 0]
        print(f"== {name}: walked {s['seconds_walked']:.3f} s, {s['n_steps']} steps, impact phases {np.round(taus, 2).tolist()}")
        print("   step velocities", [np.round(x['v'], 2).tolist() for x in s["step_velocities"]][:10])
        k = len(rec.t) - 1
        for j in (sorted({max(k - 200, 0), max(k - 50, 0), k}) if a.verbose else []):
            print(f"   t={rec.t[j]:.3f} tau={rec.info.tau[j]:.2f} st_right={bool(rec.info.stance_right[j])} z={rec.qpos[j, 2]:.3f}"
                  f" y={np.round(rec.info.y[j], 3).tolist()} u={np.round(rec.ctrl[j], 1).tolist()}")
        print("   rms", {kk: round(v, 3) for kk, v in s["output_rms"].items()}, flush=True)


if __name__ == "__main__":
    main()
