"""`hzd walk`: the Sec. IV walking controller on the simulated robot (MJX or MuJoCo C).

    hzd walk --vx VX --vy VY --seconds S [--library PATH | --gait PATH] [--schedule FILE]
             [--engine mjx|mujoco] [--start gait|stand] [--kp K1,..,K9] [--kd D1,..,D9]
             [--pd-coupling C] [--plots DIR] [--out FILE] [--json]

--library/--gait accept a library file or a single gait file (a 1 x 1 library).
JSON keys: survived, seconds_walked, velocity_error (max of |step-averaged pelvis velocity -
command| [m/s] over the steps that end more than 3 s after the start and after the last command
change of a --schedule; velocity_error_unsettled: over all steps ending after 3 s), output_rms
(per output), peak_torque (per motor, motor side [N m]), and more (see control/metrics.py).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def check_gains(g, name: str, shown=None) -> np.ndarray:
    """(9,) finite gains >= 0 in spec.OUTPUT_NAMES order as a float array, else ValueError naming `name`
    and the value (`shown`: how the user wrote it)."""
    from ..model import spec

    a = np.asarray(g, float).ravel()
    if a.shape != (len(spec.OUTPUT_NAMES),) or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name}: expected {len(spec.OUTPUT_NAMES)} finite gains >= 0 "
                         f"({', '.join(spec.OUTPUT_NAMES)}), got {shown if shown is not None else a.tolist()}")
    return a


def parse_gains(text: str | None, name: str):
    """'a,b,...' (9 numbers, spec.OUTPUT_NAMES order) -> (9,) array, or None for None."""
    if text is None:
        return None
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        vals = [np.nan]  # reported by check_gains with the text as written
    return check_gains(vals, name, repr(text))


def walk(vx: float, vy: float, seconds: float, library: str | None = None, schedule: str | None = None,
         engine: str = "mjx", start: str = "gait", terrain: str = "flat", kp=None, kd=None,
         pd_coupling: float | None = None):
    """Run one robot; returns (summary dict, Record of NumPy arrays, controller).

    kp, kd: (9,) output PD gains of eq. 21 (spec.OUTPUT_NAMES order); None = the paper's.
    pd_coupling: eq. 21's Jacobian (Params.pd_coupling: 0 decoupled, 1 the full stance-manifold one);
    None = the default."""
    from ..xla_flags import use_cpu_flags

    use_cpu_flags()
    import jax
    import jax.numpy as jnp
    import mujoco

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    if not jax.config.jax_compilation_cache_dir:  # persistent compile cache (the controller takes ~1 min to compile)
        jax.config.update("jax_compilation_cache_dir", str(Path(__file__).resolve().parents[2] / ".jax_cache"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    from ..control.controller import Obs, Params, WalkingController
    from ..control.gaits import clip_to_grid, load_gaits, nearest_x0
    from ..control.metrics import summarize
    from ..control.nominal import NominalModel
    from ..control.rollout import Schedule, load_schedule, make_mjx_rollout, rollout_mujoco
    from ..gaitlib.library import default_library_path
    from ..model import assets

    if engine not in ("mjx", "mujoco"):
        raise ValueError(f"--engine must be mjx or mujoco, got {engine!r}")
    if start not in ("gait", "stand"):
        raise ValueError(f"--start must be gait or stand, got {start!r}")
    if not seconds > 0:
        raise ValueError(f"--seconds must be positive, got {seconds}")
    if pd_coupling is not None and not 0.0 <= pd_coupling <= 1.0:
        raise ValueError(f"--pd-coupling must be in [0, 1], got {pd_coupling}")
    path = Path(library) if library else default_library_path()
    m = assets.load_model(terrain)
    lib, x0s = load_gaits(path, assets.file_hash())
    sched = load_schedule(schedule) if schedule else Schedule.constant(vx, vy)
    from . import _checks

    for c in np.asarray(sched.commands, float):  # clamping silently would walk another speed than asked
        _checks.speed_in_box(*c, lib.vx_axis, lib.vy_axis, f"{schedule}: segments" if schedule else "--vx/--vy")
    v0 = np.asarray(sched.commands[0], float)
    nominal = NominalModel.from_mjmodel(assets.load_model("flat"))
    ctl = WalkingController(nominal, lib.step_time)
    params = Params.default(nominal, command=v0)
    for name, g in (("kp", kp), ("kd", kd)):
        if g is not None:
            params = params.replace(**{name: jnp.asarray(check_gains(g, name), params.kp.dtype)})
    if pd_coupling is not None:
        params = params.replace(pd_coupling=jnp.asarray(pd_coupling, params.kp.dtype))

    d = mujoco.MjData(m)
    if start == "gait":
        x0 = nearest_x0(lib, x0s, *v0)
        d.qpos[:], d.qvel[:] = x0[:m.nq], x0[m.nq:]
        v_last = clip_to_grid(lib, v0)
    else:
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        v_last = np.zeros(2)
    mujoco.mj_forward(m, d)
    f32 = jnp.float32
    obs0 = Obs(jnp.asarray(d.qpos, f32), jnp.asarray(d.qvel, f32), jnp.zeros((), f32))
    cs = ctl.init(params, obs0, stance_right=False, v_last=v_last)
    n_steps = int(round(seconds / ctl.control_dt))
    n_sub = int(round(ctl.control_dt / m.opt.timestep))
    t0 = time.perf_counter()
    if engine == "mujoco":
        step = jax.jit(ctl.step)
        step.lower(params, cs, obs0, lib).compile()
        t1 = time.perf_counter()
        rec = rollout_mujoco(ctl, m, d, params, cs, lib, sched, n_steps, step_fn=step)
    else:
        from mujoco import mjx

        mx, dx = mjx.put_model(m), mjx.put_data(m, d)
        run = jax.jit(make_mjx_rollout(ctl, n_sub, n_steps)).lower(mx, dx, params, cs, lib, sched).compile()
        t1 = time.perf_counter()
        _, rec = jax.block_until_ready(run(mx, dx, params, cs, lib, sched))
        rec = jax.tree_util.tree_map(np.asarray, rec)
    t2 = time.perf_counter()
    s = summarize(rec, ctl.control_dt, seconds)
    s.update(engine=engine, start=start, library=str(path), terrain=terrain, command=v0.tolist(),
             kp=np.asarray(params.kp).tolist(), kd=np.asarray(params.kd).tolist(),
             pd_coupling=float(params.pd_coupling),
             schedule=str(schedule) if schedule else None, compile_seconds=t1 - t0, wall_seconds=t2 - t1,
             gait_grid={"vx": list(lib.vx_axis), "vy": list(lib.vy_axis)})
    return s, rec, ctl


def _cmd_walk(args) -> int:
    from . import _checks
    from ._output import emit

    _checks.seconds(args.seconds)
    _checks.number(args.vx, "--vx", what="a speed [m/s]")
    _checks.number(args.vy, "--vy", what="a speed [m/s]")
    if args.out:
        _checks.out_file(args.out)
    if args.plots:
        _checks.out_dir(args.plots, "--plots")
    s, rec, ctl = walk(args.vx, args.vy, args.seconds, args.library, args.schedule, args.engine, args.start,
                       kp=parse_gains(args.kp, "--kp"), kd=parse_gains(args.kd, "--kd"), pd_coupling=args.pd_coupling)
    if args.plots:
        from ..control.plots import walk_plots

        s["plots"] = walk_plots(rec, ctl, args.plots)
    if args.out:
        from ..control.record_io import save_record

        save_record(args.out, rec, s)
    human = (f"{s['engine']}: {'walked' if s['survived'] else 'FELL after'} {s['seconds_walked']:.2f} s, "
             f"{s['n_steps']} steps; velocity error 3 s after start/command changes (max over steps) "
             f"{s['velocity_error']:.3f} m/s (all steps after 3 s: {s['velocity_error_unsettled']:.3f}); "
             f"peak |u| {max(s['peak_torque'].values()):.2f} N m; compile {s['compile_seconds']:.1f} s, "
             f"run {s['wall_seconds']:.1f} s")
    short = {k: v for k, v in s.items() if k != "step_velocities"}
    emit(short if not args.full_json else s, args.json, human)
    return 0 if s["survived"] else 1


def register(sub) -> None:
    a = sub.add_parser("walk", help="walk with the Sec. IV inverse-dynamics controller")
    a.add_argument("--vx", type=float, default=0.0, help="commanded forward velocity [m/s]")
    a.add_argument("--vy", type=float, default=0.0, help="commanded lateral velocity [m/s]")
    a.add_argument("--seconds", type=float, default=20.0, help="simulated time [s]")
    a.add_argument("--library", "--gait", dest="library", help="library file or single gait file "
                   "(default gaits/cassie_library.npz)")
    a.add_argument("--schedule", help='JSON {"segments": [{"t": 0, "vx": .., "vy": ..}, ...]} (overrides --vx/--vy)')
    a.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx")
    a.add_argument("--start", choices=("gait", "stand"), default="gait",
                   help="initial state: the gait's initial state (nearest grid gait) or the standing keyframe")
    a.add_argument("--kp", help="output PD gains K_p of eq. 21, 9 comma-separated numbers in spec.OUTPUT_NAMES "
                   "order (default: the paper's 900,500,300,250,200,200,200,200,25)")
    a.add_argument("--kd", help="output PD gains K_d, 9 comma-separated numbers (default: the paper's)")
    a.add_argument("--pd-coupling", type=float, default=None,
                   help="eq. 21's Jacobian: 0 the decoupled form of the authors' released code (default), "
                        "1 the full stance-manifold Jacobian, between: the coupling entries scaled")
    a.add_argument("--plots", help="folder for Fig. 6/7-style plots")
    a.add_argument("--out", help="write the recorded rollout (.npz)")
    a.add_argument("--full-json", action="store_true", help="include per-step velocities in the JSON")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_walk)
