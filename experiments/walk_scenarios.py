"""The issue's walking scenarios in MuJoCo C (controller jitted once, reused for every run).

    python -m experiments.walk_scenarios [--library PATH | --gaits DIR] [--seconds 20] [--out FILE] [--plots DIR]

For each scenario (command or schedule) the gait is the library (default: the shipped one; or, with
--gaits DIR, the single gait file in DIR nearest to the command: the controller then selects nothing by
v_bar, which is not the paper's controller), the start is that gait's initial state,
and each parameter set of --variants runs (default: the paper's gains only).
Results (the `hzd walk` summary per run) go to a JSON file, written atomically after each run
(a rerun skips finished runs).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()

from experiments._plant import PLANT_DAMPING_HELP, apply_joint_damping

SCENARIOS = {
    "in_place": [(0.0, 0.0, 0.0)],
    "forward_0.5": [(0.0, 0.5, 0.0)],
    "forward_1.0": [(0.0, 1.0, 0.0)],
    "backward_-0.5": [(0.0, -0.5, 0.0)],
    "lateral_+0.3": [(0.0, 0.0, 0.3)],
    "lateral_-0.3": [(0.0, 0.0, -0.3)],
    "diagonal": [(0.0, 0.5, 0.3)],
    "joystick": [(0.0, 0.0, 0.0), (5.0, 0.5, 0.0), (10.0, 0.5, 0.3), (15.0, -0.3, 0.0)],
}


def run_from_gait(ctl, m, lib, x0s, p, sched, v0, seconds, step):
    """One MuJoCo C run: the plant starts at the initial state of the grid gait nearest v0, the controller
    with command v0 and v_bar = v0 (clipped to the grid), then follows `sched`. Returns (Record, summary)."""
    import jax.numpy as jnp
    import mujoco

    from hzd_jax.control.controller import Obs
    from hzd_jax.control.gaits import clip_to_grid, nearest_x0
    from hzd_jax.control.metrics import summarize
    from hzd_jax.control.rollout import rollout_mujoco

    fdt = p.kp.dtype
    d = mujoco.MjData(m)
    x0 = nearest_x0(lib, x0s, *v0)
    d.qpos[:], d.qvel[:] = x0[:m.nq], x0[m.nq:]
    mujoco.mj_forward(m, d)
    p = p.replace(command=jnp.asarray(v0, fdt))
    obs0 = Obs(jnp.asarray(d.qpos, fdt), jnp.asarray(d.qvel, fdt), jnp.zeros((), fdt))
    cs = ctl.init(p, obs0, v_last=clip_to_grid(lib, v0))
    rec = rollout_mujoco(ctl, m, d, p, cs, lib, sched, int(round(seconds / ctl.control_dt)), step_fn=step)
    return rec, summarize(rec, ctl.control_dt, seconds)


def main(argv=None):
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from hzd_jax.control.controller import Params, WalkingController
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.control.rollout import Schedule
    from hzd_jax.model import assets

    ap = argparse.ArgumentParser()
    ap.add_argument("--library", default=None, help="gait library file (default: the shipped library)")
    ap.add_argument("--gaits", default=None, help="a folder of single gait files instead of a library")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--out", default="experiments/results/walk_scenarios.json")
    ap.add_argument("--plots")
    ap.add_argument("--only", help="scenario names separated by ','")
    ap.add_argument("--variants", default='{"paper": {}}',
                    help='JSON {name: {Params field: value}}, e.g. \'{"paper": {}, "fp_y_0.05": {"fp_kp": [0.1, 0.05]}}\'')
    ap.add_argument("--plant-damping", default=None, help=PLANT_DAMPING_HELP)
    ap.add_argument("--float64", action="store_true",
                    help="run the controller in float64 (gains, library, measurements), not the fast path's float32")
    a = ap.parse_args(argv)
    if a.float64:
        jax.config.update("jax_enable_x64", True)
    fdt = jnp.float64 if a.float64 else jnp.float32  # the controller's dtype
    m = assets.load_model("flat")
    mh = assets.file_hash()
    nm = NominalModel.from_mjmodel(m)  # the controller's model: before any plant change
    plant_damping = apply_joint_damping(m, a.plant_damping)
    if a.library and a.gaits:
        raise SystemExit("walk_scenarios: give --library or --gaits, not both")
    if not a.gaits:
        from hzd_jax.gaitlib.library import default_library_path

        a.library = a.library or str(default_library_path())
    if a.library:
        sources = {"library": load_gaits(a.library, mh, dtype=fdt) + (a.library,)}
    else:
        files = sorted(Path(a.gaits).glob("*.npz"))
        if not files:
            raise FileNotFoundError(f"no gait files in {a.gaits}")
        sources = {}
        for f in files:
            lib, x0 = load_gaits(f, mh, dtype=fdt)
            sources[str(f)] = (lib, x0, str(f))
    ctl = WalkingController(nm, 0.4)
    base = Params.default(nm, dtype=fdt)
    variants = {name: base.replace(**{k: jnp.asarray(v, fdt) for k, v in ov.items()})
                for name, ov in json.loads(a.variants).items()}
    step = jax.jit(ctl.step)
    out = Path(a.out)
    results = json.loads(out.read_text()) if out.exists() else {}
    names = a.only.split(",") if a.only else list(SCENARIOS)
    for name in names:
        segs = SCENARIOS[name]
        sched = Schedule(jnp.asarray([s[0] for s in segs], fdt), jnp.asarray([[s[1], s[2]] for s in segs], fdt))
        v0 = np.asarray(segs[0][1:], float)
        # the gait source: the library, or the single gait nearest to the first command
        key = min(sources, key=lambda k: np.hypot(sources[k][0].vx_axis[0] - v0[0], sources[k][0].vy_axis[0] - v0[1])) \
            if not a.library else "library"
        lib, x0s, src = sources[key]
        for vname, p in variants.items():
            rid = f"{name}/{vname}"
            if rid in results:
                continue
            rec, s = run_from_gait(ctl, m, lib, x0s, p, sched, v0, a.seconds, step)
            s.update(gait=src, variant=vname, scenario=name, schedule=[list(x) for x in segs], engine="mujoco",
                     plant_damping=plant_damping, controller_dtype=jnp.dtype(fdt).name)
            results[rid] = s
            print(f"{rid}: walked {s['seconds_walked']:.2f} s ({s['n_steps']} steps), gait {Path(src).name}, "
                  f"velocity error {s['velocity_error']:.3f}", flush=True)
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = out.with_suffix(".json.part")
            tmp.write_text(json.dumps(results, indent=1, default=float))
            tmp.replace(out)
            if a.plots:
                from hzd_jax.control.plots import walk_plots

                walk_plots(rec, ctl, Path(a.plots) / rid.replace("/", "_"))
    return results


if __name__ == "__main__":
    main()
