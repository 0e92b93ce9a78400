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


def walk(vx: float, vy: float, seconds: float, library: str | None = None, schedule: str | None = None,
         engine: str = "mjx", start: str = "gait", terrain: str = "flat", kp=None, kd=None,
         pd_coupling: float | None = None, params_file: str | None = None):
    """One robot on the rollout engine; returns (summary dict, WalkRecord, WalkingController).

    The summary holds the same metrics as a sweep row (hzd_jax.sim.metrics.finalize: survived,
    fail_time, cause, vel_rmse, ...) plus the step-averaged velocity error and per-output / per-motor
    figures (hzd_jax.sim.metrics.summarize). Failure: the engine's FailureRule, as in `hzd sweep`.
    kp, kd: (9,) output PD gains of eq. 21 (spec.OUTPUT_NAMES order); pd_coupling: eq. 21's Jacobian;
    params_file: a parameter file (`hzd tune`'s best_params.json); None = the controller's defaults."""
    import jax
    import mujoco

    from ..control.lab_adapter import make_walking_spec
    from ..gaitlib.library import default_library_path
    from ..interface import CONTROL_DT
    from ..lab.config import controller_schema
    from ..lab.controller import apply_overrides, read_params_file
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
    if params_file:
        params = apply_overrides(params, schema, read_params_file(params_file), str(params_file))
    gains = {"kp": None if kp is None else check_gains(kp, "kp").tolist(),
             "kd": None if kd is None else check_gains(kd, "kd").tolist(), "pd_coupling": pd_coupling}
    params = apply_overrides(params, schema, gains, "--")
    times, cmds = load_schedule(schedule) if schedule else (np.zeros(1), np.array([[vx, vy]], float))
    lib = spec_.controller.library
    for c in np.asarray(cmds, float):  # clamping silently would walk another speed than asked
        _checks.speed_in_box(*c, lib.vx_axis, lib.vy_axis, f"{schedule}: segments" if schedule else "--vx/--vy")
    v0 = cmds[0]
    if start == "gait":
        q0, qd0 = spec_.initial_state(v0)
    else:
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
        q0, qd0 = d.qpos.copy(), np.zeros(m.nv)
    ids = eng.scene_ids(m)
    setup = eng.make_setup(m, ids, seconds, 1.0 / CONTROL_DT, record_extra=True)
    mass = float(m.body_mass[ids.robot_bodies].sum())
    robot = eng.robot_inputs(params, cmds, mass, command_times=times)
    ctl = spec_.controller
    t0 = time.perf_counter()
    if engine == "mujoco":
        t1 = t0
        met, traj = eng.rollout_mujoco(m, setup, ctl, robot, q0, qd0)
    else:
        from mujoco import mjx

        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = q0, qd0
        mujoco.mj_forward(m, d)
        mx, dx = mjx.put_model(m), mjx.put_data(m, d)
        run = jax.jit(eng.make_rollout(m, setup, ctl)).lower(mx, dx, robot).compile()
        t1 = time.perf_counter()
        met, traj = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(run(mx, dx, robot)))
    t2 = time.perf_counter()
    rec = WalkRecord(t=frame_times(traj, CONTROL_DT), qpos=traj.qpos, qvel=traj.qvel, ctrl=traj.ctrl, tau=traj.tau,
                     command=traj.command, tracking_error=traj.tracking_error, impact=traj.impact,
                     alive=traj.alive, info=traj.extra)
    met1 = {k: np.asarray(v)[None] for k, v in dataclasses.asdict(met).items()}
    row = {k: (v[0].item() if hasattr(v[0], "item") else v[0]) for k, v in finalize(met1, seconds, np.array([mass])).items()}
    s = {f"row_{k}": v for k, v in row.items()}
    s.update(summarize(rec, CONTROL_DT, seconds))
    s.update(survived=bool(row["survived"]), cause=str(row["cause"]),
             engine=engine, start=start, library=str(path), terrain=terrain, command=v0.tolist(),
             kp=np.asarray(params.kp).tolist(), kd=np.asarray(params.kd).tolist(),
             pd_coupling=float(params.pd_coupling),
             schedule=str(schedule) if schedule else None, compile_seconds=t1 - t0, wall_seconds=t2 - t1,
             gait_grid={"vx": list(ctl.library.vx_axis), "vy": list(ctl.library.vy_axis)})
    return s, rec, ctl.walking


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
                       kp=parse_gains(args.kp, "--kp"), kd=parse_gains(args.kd, "--kd"), pd_coupling=args.pd_coupling,
                       params_file=args.params)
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
    a.add_argument("--params", help="parameter file (JSON {\"params\": {name: value}}, e.g. hzd tune's best_params.json)")
    a.add_argument("--plots", help="folder for Fig. 6/7-style plots")
    a.add_argument("--out", help="write the recorded rollout (.npz)")
    a.add_argument("--full-json", action="store_true", help="include per-step velocities in the JSON")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_walk)
