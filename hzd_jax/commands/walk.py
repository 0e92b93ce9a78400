"""`hzd walk`: the Sec. IV walking controller on the simulated robot (MJX or MuJoCo C).

    hzd walk --vx VX --vy VY --seconds S [--library PATH | --gait PATH] [--schedule FILE]
             [--engine mjx|mujoco] [--start gait|stand] [--kp K1,..,K9] [--kd D1,..,D9]
             [--pd-coupling C] [--plots DIR] [--out FILE] [--json]

--library/--gait accept a library file or a single gait file (a 1 x 1 library).
One robot on the rollout engine (hzd_jax.sim.engine), judged by the same failure rule and metrics
as a sweep row (JSON keys row_*: hzd_jax.sim.metrics.finalize), plus: survived, seconds_walked,
velocity_error (max of |step-averaged pelvis velocity - command| [m/s] over the steps that end more
than 3 s after the start and after the last command change of a --schedule;
velocity_error_unsettled: over all steps ending after 3 s), output_rms (per output), peak_torque
(per motor, motor side [N m]), and more (hzd_jax.sim.metrics.summarize).
"""

from __future__ import annotations

import dataclasses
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


def load_schedule(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(times (K,) [s], commands (K, 2) [m/s]) of a JSON schedule {"segments": [{"t": s, "vx": m/s, "vy": m/s}, ...]}
    (t increasing, first t = 0)."""
    import json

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
            if not isinstance(s, dict) or isinstance(s.get(k), bool) or not isinstance(s.get(k), (int, float)) \
                    or not np.isfinite(s[k]):
                raise ValueError(f"{path}: segments[{i}].{k} must be a finite number")
        ts.append(float(s["t"]))
        cs.append((float(s["vx"]), float(s["vy"])))
    if ts[0] != 0.0:
        raise ValueError(f"{path}: segments[0].t must be 0, got {ts[0]}")
    if any(b <= a for a, b in zip(ts, ts[1:])):
        raise ValueError(f"{path}: segments[*].t must increase, got {ts}")
    return np.asarray(ts), np.asarray(cs)


@dataclasses.dataclass
class WalkRecord:
    """One robot's recorded rollout at every control step (NumPy, leading axis time): the engine's
    Frame fields plus t [s] and the walking controller's Info as `info`."""

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    tau: np.ndarray
    command: np.ndarray
    tracking_error: np.ndarray
    impact: np.ndarray
    alive: np.ndarray
    info: object


#: Start perturbation of robot k >= 1 of a batch (robot 0 starts at the gait's own state): base
#: velocity x, y + U(-0.1, 0.1) m/s and base angular velocity + N(0, 0.1^2) rad/s per axis.
START_VEL_SPREAD, START_RATE_STD = 0.1, 0.1


def perturbed_start(q0, qd0, k: int, seed: int = 0):
    """(qpos, qvel) of robot k of a batch: robot 0 unperturbed, robot k >= 1 perturbed (seeded by (seed, k))."""
    q, qd = np.array(q0, float), np.array(qd0, float)
    if k > 0:
        rng = np.random.default_rng([seed, k])
        qd[0:2] += rng.uniform(-START_VEL_SPREAD, START_VEL_SPREAD, 2)  # U(-0.1, 0.1) m/s
        qd[3:6] += rng.normal(0.0, START_RATE_STD, 3)  # N(0, 0.1^2) rad/s
    return q, qd


def walk_many(schedules, seconds: float, robots: int = 1, library: str | None = None, engine: str = "mjx",
              start: str = "gait", terrain: str = "flat", kp=None, kd=None, pd_coupling: float | None = None,
              params_file: str | None = None, seed: int = 0, record_extra: bool = True,
              where: str = "--vx/--vy", preset: str = "paper"):
    """`robots` robots per schedule on the rollout engine, MJX in one batched call (or MuJoCo C one by one).

    schedules: list of (times (K,) [s], commands (K, 2) [m/s]). Robot 0 of a schedule starts from the
    gait's state, robots k >= 1 from perturbed_start. Returns (list over schedules of lists over robots
    of (summary, WalkRecord)), the WalkingController): the summary holds the same metrics as a sweep row
    (keys row_*: hzd_jax.sim.metrics.finalize) plus the step-averaged velocity error and per-output /
    per-motor figures (hzd_jax.sim.metrics.summarize). Failure: the engine's FailureRule, as in `hzd sweep`.
    kp, kd: (9,) output PD gains of eq. 21 (spec.OUTPUT_NAMES order); pd_coupling: eq. 21's Jacobian;
    params_file: a parameter file (`hzd tune`'s best_params.json); None = the controller's defaults.
    where: what names the commands in the error for a speed outside the library's box."""
    import jax
    import jax.numpy as jnp
    import mujoco

    from ..control.lab_adapter import make_walking_spec
    from ..gaitlib.library import default_library_path
    from ..interface import CONTROL_DT
    from ..lab.config import controller_schema
    from ..lab.controller import apply_overrides, preset_and_file
    from ..lab.sweep import setup_jax
    from ..model import assets
    from ..sim import engine as eng
    from ..sim.metrics import finalize, frame_times, summarize

    setup_jax()
    if engine not in ("mjx", "mujoco"):
        raise ValueError(f"--engine must be mjx or mujoco, got {engine!r}")
    if start not in ("gait", "stand"):
        raise ValueError(f"--start must be gait or stand, got {start!r}")
    if not seconds > 0:
        raise ValueError(f"--seconds must be positive, got {seconds}")
    if not (isinstance(robots, int) and robots >= 1):
        raise ValueError(f"--robots must be a positive integer, got {robots}")
    if pd_coupling is not None and not 0.0 <= pd_coupling <= 1.0:
        raise ValueError(f"--pd-coupling must be in [0, 1], got {pd_coupling}")
    path = Path(library) if library else default_library_path()
    m = assets.load_model(terrain)
    from ..gaitlib.record import open_npz
    from . import _checks

    open_npz(path).close()  # a missing, empty or truncated file: one GaitFileError naming it
    spec_ = make_walking_spec(assets.load_model("flat"), path, model_hash=assets.file_hash())
    schema = controller_schema("walking")
    params = spec_.params
    params = apply_overrides(params, schema, *preset_and_file(preset, params_file, "--preset"))
    gains = {"kp": None if kp is None else check_gains(kp, "kp").tolist(),
             "kd": None if kd is None else check_gains(kd, "kd").tolist(), "pd_coupling": pd_coupling}
    params = apply_overrides(params, schema, gains, "--")
    for _, c in schedules:  # clamping silently would walk another speed than asked
        lib = spec_.controller.library
        for v in np.asarray(c, float):
            _checks.speed_in_box(*v, lib.vx_axis, lib.vy_axis, where)
    ids = eng.scene_ids(m)
    setup = eng.make_setup(m, ids, seconds, 1.0 / CONTROL_DT, record_extra=record_extra)
    mass = float(m.body_mass[ids.robot_bodies].sum())
    n_seg = max(len(t) for t, _ in schedules)
    starts, robots_in = [], []
    for times, cmds in schedules:
        # pad to n_seg segments (never reached: they start after the rollout ends)
        t_pad = np.concatenate([np.asarray(times, float), seconds + 1.0 + np.arange(n_seg - len(times))])
        c_pad = np.concatenate([np.asarray(cmds, float), np.repeat(np.asarray(cmds, float)[-1:], n_seg - len(cmds), 0)])
        if start == "gait":
            q0, qd0 = spec_.initial_state(np.asarray(cmds[0], float))
        else:
            d = mujoco.MjData(m)
            mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
            q0, qd0 = d.qpos.copy(), np.zeros(m.nv)
        for k in range(robots):
            starts.append(perturbed_start(q0, qd0, k, seed))
            robots_in.append(eng.robot_inputs(params, c_pad, mass, command_times=t_pad, seed=k))
    ctl = spec_.controller
    t0 = time.perf_counter()
    if engine == "mujoco":
        t1 = t0
        outs = [eng.rollout_mujoco(m, setup, ctl, r, q, qd) for r, (q, qd) in zip(robots_in, starts)]
    else:
        from mujoco import mjx

        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        mx, dx = mjx.put_model(m), mjx.put_data(m, d)
        dt = dx.qpos.dtype
        dxb = jax.vmap(lambda q, v: dx.replace(qpos=q, qvel=v))(jnp.asarray(np.stack([q for q, _ in starts]), dt),
                                                               jnp.asarray(np.stack([v for _, v in starts]), dt))
        rb = eng.stack_inputs(robots_in)
        run = jax.jit(jax.vmap(eng.make_rollout(m, setup, ctl), in_axes=(None, 0, 0))).lower(mx, dxb, rb).compile()
        t1 = time.perf_counter()
        met, traj = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(run(mx, dxb, rb)))
        outs = [jax.tree_util.tree_map(lambda a, i=i: a[i], (met, traj)) for i in range(len(starts))]
    t2 = time.perf_counter()
    results = []
    for i, (met, traj) in enumerate(outs):
        rec = WalkRecord(t=frame_times(traj, CONTROL_DT), qpos=traj.qpos, qvel=traj.qvel, ctrl=traj.ctrl,
                         tau=traj.tau, command=traj.command, tracking_error=traj.tracking_error,
                         impact=traj.impact, alive=traj.alive, info=traj.extra)
        met1 = {k: np.asarray(v)[None] for k, v in dataclasses.asdict(met).items()}
        row = {k: (v[0].item() if hasattr(v[0], "item") else v[0])
               for k, v in finalize(met1, seconds, np.array([mass])).items()}
        s = {f"row_{k}": v for k, v in row.items()}
        s.update(summarize(rec, CONTROL_DT, seconds))
        times, cmds = schedules[i // robots]
        s.update(survived=bool(row["survived"]), cause=str(row["cause"]), robot=i % robots,
                 engine=engine, start=start, library=str(path), terrain=terrain,
                 command=np.asarray(cmds[0], float).tolist(),
                 kp=np.asarray(params.kp).tolist(), kd=np.asarray(params.kd).tolist(),
                 pd_coupling=float(params.pd_coupling), compile_seconds=t1 - t0, wall_seconds=t2 - t1,
                 gait_grid={"vx": list(ctl.library.vx_axis), "vy": list(ctl.library.vy_axis)})
        results.append((s, rec))
    per = [results[k * robots:(k + 1) * robots] for k in range(len(schedules))]
    return per, ctl.walking


def walk(vx: float, vy: float, seconds: float, library: str | None = None, schedule: str | None = None,
         engine: str = "mjx", start: str = "gait", terrain: str = "flat", kp=None, kd=None,
         pd_coupling: float | None = None, params_file: str | None = None, preset: str = "paper"):
    """One robot (walk_many with one schedule: --schedule's, or the constant (vx, vy)); returns
    (summary dict, WalkRecord, WalkingController)."""
    sched = load_schedule(schedule) if schedule else (np.zeros(1), np.array([[vx, vy]], float))
    per, ctl = walk_many([sched], seconds, 1, library, engine, start, terrain, kp, kd, pd_coupling, params_file,
                         where=f"{schedule}: segments" if schedule else "--vx/--vy", preset=preset)
    s, rec = per[0][0]
    s["schedule"] = str(schedule) if schedule else None
    return s, rec, ctl


#: A scenario passes (`hzd walk --scenario`): it walks the whole time and its step-averaged velocity
#: error (hzd_jax.sim.metrics.summarize) stays within this [m/s].
SCENARIO_TOLERANCE = 0.1


def walk_scenarios(names, seconds: float = 20.0, robots: int = 1, **kw) -> dict:
    """The named walking scenarios (hzd_jax.control.scenarios.SCENARIOS; 'all' for every one), `robots`
    robots each (see walk_many), in one batched call. Returns {scenario: {walked, within, robots,
    worst_error, errors}} plus 'all': {walked, within, robots}."""
    from ..control.scenarios import SCENARIOS

    names = list(SCENARIOS) if list(names) == ["all"] else list(names)
    for n in names:
        if n not in SCENARIOS:
            raise ValueError(f"--scenario: unknown scenario {n!r}; expected 'all' or one of {list(SCENARIOS)}")
    scheds = [(np.array([t for t, _, _ in SCENARIOS[n]]), np.array([(vx, vy) for _, vx, vy in SCENARIOS[n]]))
              for n in names]
    per, _ = walk_many(scheds, seconds, robots, record_extra=False, **kw)
    out = {}
    for n, runs in zip(names, per):
        errs = [s["velocity_error"] for s, _ in runs]
        walked = [bool(s["survived"]) for s, _ in runs]
        within = [w and bool(np.isfinite(e)) and e <= SCENARIO_TOLERANCE for w, e in zip(walked, errs)]
        out[n] = {"walked": int(sum(walked)), "within": int(sum(within)), "robots": len(runs),
                  "worst_error": float(np.nanmax(errs)) if np.isfinite(errs).any() else None,
                  "errors": [None if not np.isfinite(e) else float(e) for e in errs]}
    out["all"] = {k: sum(v[k] for kk, v in out.items()) for k in ("walked", "within", "robots")}
    out["wall_seconds"] = per[0][0][0]["wall_seconds"]
    out["compile_seconds"] = per[0][0][0]["compile_seconds"]
    return out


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

    if args.scenario:
        r = walk_scenarios(args.scenario, args.seconds, args.robots, library=args.library, engine=args.engine,
                           kp=parse_gains(args.kp, "--kp"), kd=parse_gains(args.kd, "--kd"),
                           pd_coupling=args.pd_coupling, params_file=args.params, preset=args.preset)
        lines = [f"{n}: walked {v['walked']}/{v['robots']}, within {SCENARIO_TOLERANCE} m/s {v['within']}/{v['robots']}, "
                 f"worst {v['worst_error'] if v['worst_error'] is None else round(v['worst_error'], 3)} m/s"
                 for n, v in r.items() if isinstance(v, dict) and n != "all"]
        a = r["all"]
        lines.append(f"all: walked {a['walked']}/{a['robots']}, within {a['within']}/{a['robots']}")
        emit(r, args.json, "\n".join(lines))
        return 0 if a["within"] == a["robots"] else 1

    s, rec, ctl = walk(args.vx, args.vy, args.seconds, args.library, args.schedule, args.engine, args.start,
                       kp=parse_gains(args.kp, "--kp"), kd=parse_gains(args.kd, "--kd"), pd_coupling=args.pd_coupling,
                       params_file=args.params, preset=args.preset)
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
    a.add_argument("--scenario", action="append", help="a walking scenario of hzd_jax.control.scenarios "
                   "(repeatable; 'all' for every one): its robots walk it batched, judged within 0.1 m/s")
    a.add_argument("--robots", type=int, default=1, help="with --scenario: robots per scenario (robot 0 from "
                   "the gait's state, the others from perturbed starts)")
    a.add_argument("--preset", default="paper", help="named parameter set (hzd_jax.control.controller.PRESETS, e.g. "
                   "paper, robust_push, robust_mismatch; an unknown name lists them all); --params, --kp, --kd, "
                   "--pd-coupling apply on top")
    a.add_argument("--params", help="parameter file (JSON {\"params\": {name: value}}, e.g. hzd tune's best_params.json)")
    a.add_argument("--plots", help="folder for Fig. 6/7-style plots")
    a.add_argument("--out", help="write the recorded rollout (.npz)")
    a.add_argument("--full-json", action="store_true", help="include per-step velocities in the JSON")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_walk)
