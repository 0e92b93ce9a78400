"""Batched search over the regulator gains the paper does not give (foot placement K~p, K~d) and a few
controller settings, on the shipped gait library, in MJX (GPU-sized; runs on CPU for a smoke test).

    python -m experiments.walk_tune [--library gaits/cassie_library.npz] [--seconds 10] [--out FILE] [--tiny]

Every combination of the GRID below runs with every command of COMMANDS (one robot each), from the
library gait's initial state nearest to the command, paper gains (eq. 21) otherwise; with --seeds K,
K robots per (combination, command): seed 0 from the gait's state, seeds 1.. with the pelvis velocity
(x, y) and yaw rate perturbed by N(0, --perturb^2) (the walking is chaotic near its margins, so one
run per setting is weak evidence). Per robot: survival time (pelvis above 0.6 m, finite state) and
the largest |step-averaged velocity - command| over the steps judged as hzd walk judges them (ending
more than 3 s after the start and after the last command change; here the controller's v_bar,
sampled every 50 ms, from 3.4 s after). Per combination: robots survived, robots that pass (survive
and stay within 0.1 m/s), and the worst velocity error among the survivors. Results as JSON.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time

from experiments._plant import PLANT_DAMPING_HELP, apply_joint_damping
from experiments.walk_scenarios import SCENARIOS

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
# PITFALLS.md's settings against stalls of batched MJX on a 2-core CPU (hzd walk and the tests use them too):
# without them this program hung twice at batch 64 on this VM (all threads idle in futex waits, no CPU time
# for minutes); harmless on a GPU
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()

COMMANDS = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (-0.5, 0.0), (0.0, 0.3), (0.0, -0.3), (0.5, 0.3)]
#: The issue's joystick schedule (segment start [s], vx, vy), run with --joystick as an extra "command".
JOYSTICK = SCENARIOS["joystick"]
#: Scalar Params fields a grid may set directly (besides the per-axis keys fp_kp_x, ... below).
SCALAR_KEYS = ("foot_moment_cap", "impact_height", "impact_tau_min", "tau_max", "stance_foot_pd", "pd_coupling",
               "acc_decay")
#: Per-axis Params fields a grid may set as NAME_x / NAME_y (or NAME for both axes); kp_I / kd_I set the
#: PD gains of output I (spec.OUTPUT_NAMES order) alone.
AXIS_KEYS = ("fp_kp", "fp_kd", "acc_kv", "acc_ki", "command_rate", "command_ff")
PASS_ERROR = 0.1  # [m/s] the tolerance on the step-averaged velocity
GRID = {
    "fp_kp_x": [0.1, 0.2],
    "fp_kp_y": [0.05, 0.1, 0.2, 0.3],
    "fp_kd_y": [0.0, 0.05, 0.15],
    "foot_moment_cap": [1.0, 0.5],
    "acc_kv_y": [0.6, 1.5],
}
RECORD_DT = 0.05  # [s]


def perturbation(cmd, k: int, std: float):
    """Robot k's initial (vx, vy, yaw rate) perturbation for command `cmd`: N(0, std^2), drawn from a seed
    of (command, k) alone, so robot k starts the same in every grid combination and every run with that
    command (paired comparisons). Until 2026-12-13 one generator was drawn in row order, so each
    combination of a grid got other perturbed starts."""
    import zlib

    import numpy as np

    key = cmd if cmd == "joystick" else f"{float(cmd[0]):+.3f},{float(cmd[1]):+.3f}"
    return np.random.default_rng([zlib.crc32(key.encode()), k]).normal(0.0, std, 3)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", default="gaits/cassie_library.npz")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--out", default="experiments/results/walk_tune.json")
    ap.add_argument("--tiny", action="store_true", help="2 combinations x 2 commands x 0.2 s (CPU smoke test)")
    ap.add_argument("--grid", help="JSON {setting: [values]} instead of GRID")
    ap.add_argument("--joystick", action="store_true", help="also run the issue's joystick schedule (JOYSTICK)")
    ap.add_argument("--exact", action="store_true",
                    help="record every control step and judge each robot with hzd walk's metric (control.metrics."
                         "summarize: step velocities between impacts); memory grows with batch x seconds")
    ap.add_argument("--commands", help="JSON [[vx, vy], ...] instead of COMMANDS")
    ap.add_argument("--seeds", type=int, default=1, help="robots per (combination, command); seed 0 unperturbed")
    ap.add_argument("--perturb", type=float, default=0.05,
                    help="std of the initial pelvis velocity (x, y) [m/s] and yaw rate [rad/s] perturbation")
    ap.add_argument("--plant-damping", default=None, help=PLANT_DAMPING_HELP)
    a = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    from hzd_jax.control.controller import Obs, Params, WalkingController
    from hzd_jax.control.metrics import SETTLE_TIME, summarize
    from hzd_jax.control.gaits import clip_to_grid, load_gaits, nearest_x0
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.control.rollout import Schedule, make_mjx_rollout
    from hzd_jax.model import assets

    jax.config.update("jax_default_matmul_precision", "highest")
    jax.config.update("jax_cpu_enable_async_dispatch", False)  # PITFALLS.md, with XLA_FLAGS above
    grid, seconds = (json.loads(a.grid) if a.grid else GRID), a.seconds
    commands = [tuple(c) for c in json.loads(a.commands)] if a.commands else list(COMMANDS)
    if a.tiny:
        grid, commands, seconds = {"fp_kp_y": [0.1, 0.2]}, COMMANDS[:2], 0.2
    if a.joystick:
        commands.append("joystick")
    names = list(grid)
    combos = [dict(zip(names, v)) for v in itertools.product(*grid.values())]
    if a.seeds < 1:
        raise ValueError(f"--seeds: expected >= 1, got {a.seeds}")
    rows = [(ci, cmd, k) for ci in range(len(combos)) for cmd in commands for k in range(a.seeds)]
    batch = len(rows)

    m = assets.load_model("flat")
    lib, x0s = load_gaits(a.library, assets.file_hash())
    nm = NominalModel.from_mjmodel(m)  # the controller's model: before any plant change
    plant_damping = apply_joint_damping(m, a.plant_damping)
    ctl = WalkingController(nm, lib.step_time)
    f32 = jnp.float32
    base = Params.default(nm)

    def segments(cmd):
        """(times (4,), commands (4, 2)): the joystick schedule, or a constant command padded to 4 segments."""
        segs = JOYSTICK if cmd == "joystick" else [(t, *cmd) for t, _, _ in JOYSTICK]
        return [s[0] for s in segs], [s[1:] for s in segs]

    def first(cmd):
        return tuple(segments(cmd)[1][0])

    def params_of(combo, cmd):
        p = base.replace(command=jnp.asarray(first(cmd), f32))
        upd, vec, touched = {}, {k: np.asarray(getattr(base, k), float).copy() for k in AXIS_KEYS + ("kp", "kd")}, set()
        for key, v in combo.items():
            if key in SCALAR_KEYS:
                upd[key] = jnp.asarray(v, f32)
                continue
            name, _, sfx = key.rpartition("_")
            if key in AXIS_KEYS:
                name, i = key, slice(None)
            elif name in AXIS_KEYS and sfx in ("x", "y"):
                i = "xy".index(sfx)
            elif name in ("kp", "kd") and sfx.isdigit() and int(sfx) < len(base.kp):
                i = int(sfx)  # one output's PD gain: kp_8 = the swing foot pitch's K_p
            else:
                raise ValueError(f"grid: unknown setting {key!r}; known: {list(SCALAR_KEYS)}, {list(AXIS_KEYS)} "
                                 f"(also with _x / _y), kp_I / kd_I")
            vec[name][i] = v
            touched.add(name)
        upd.update({k: jnp.asarray(vec[k], f32) for k in touched})
        return p.replace(**upd)

    plist = [params_of(combos[ci], cmd) for ci, cmd, _ in rows]
    params = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *plist)
    d = mujoco.MjData(m)
    qpos, qvel = [], []
    for _, cmd, k in rows:
        x0 = nearest_x0(lib, x0s, *first(cmd))
        qpos.append(x0[:m.nq])
        v = np.array(x0[m.nq:], float)
        if k > 0:  # pelvis linear velocity x, y and yaw rate (qvel 0, 1, 5)
            v[[0, 1, 5]] += perturbation(cmd, k, a.perturb)
        qvel.append(v)
    mx = mjx.put_model(m)
    mujoco.mj_forward(m, d)
    dx1 = mjx.put_data(m, d)
    dxb = jax.vmap(lambda q, v: mjx.forward(mx, dx1.replace(qpos=q, qvel=v)))(jnp.asarray(np.array(qpos), f32),
                                                                            jnp.asarray(np.array(qvel), f32))
    cs = jax.vmap(lambda p, q, v, vl: ctl.init(p, Obs(q, v, jnp.zeros((), f32)), stance_right=False, v_last=vl))(
        params, dxb.qpos, dxb.qvel, clip_to_grid(lib, jnp.asarray(np.array([first(c) for _, c, _ in rows]), f32)))
    n_steps = int(round(seconds / ctl.control_dt))
    n_sub = int(round(ctl.control_dt / m.opt.timestep))
    every = 1 if a.exact else max(1, int(round(RECORD_DT / ctl.control_dt)))
    n_steps -= n_steps % every
    sched = Schedule(jnp.asarray(np.array([segments(c)[0] for _, c, _ in rows]), f32),
                     jnp.asarray(np.array([segments(c)[1] for _, c, _ in rows]), f32))
    run = jax.vmap(make_mjx_rollout(ctl, n_sub, n_steps, record_every=every), in_axes=(None, 0, 0, 0, None, 0))
    t0 = time.perf_counter()
    comp = jax.jit(run).lower(mx, dxb, params, cs, lib, sched).compile()
    t1 = time.perf_counter()
    print(f"batch {batch}: compiled in {t1 - t0:.1f} s", flush=True)
    _, rec = jax.block_until_ready(comp(mx, dxb, params, cs, lib, sched))
    t2 = time.perf_counter()
    print(f"batch {batch}: ran in {t2 - t1:.1f} s; judging each robot", flush=True)
    t = np.asarray(rec.t)[0] + ctl.control_dt * every  # time at the end of each recorded chunk
    alive = np.asarray(rec.alive)  # (batch, n_rec)
    v_last = np.asarray(rec.info.v_last)  # (batch, n_rec, 2)
    cmd_t = np.asarray(rec.command)  # (batch, n_rec, 2) the command at each record
    results = []
    for b, (ci, cmd, k) in enumerate(rows):
        dead = np.nonzero(~alive[b])[0]
        survived = seconds if len(dead) == 0 else float(t[dead[0]])
        # command changes: the joystick schedule's segment starts; a constant command (padded to the same 4
        # segments) has none after t = 0
        t_change = np.asarray(segments(cmd)[0] if cmd == "joystick" else [0.0], float)
        since = t - t_change[np.maximum(np.searchsorted(t_change, t, side="right") - 1, 0)]
        late = (since >= SETTLE_TIME + ctl.step_time) & (t >= SETTLE_TIME + ctl.step_time) & alive[b]
        err = float(np.linalg.norm(v_last[b, late] - cmd_t[b, late], axis=-1).max()) if late.any() else float("nan")
        row = {"combo": ci, "command": cmd if cmd == "joystick" else list(cmd), "seed": k,
               "survived_s": survived, "velocity_error": err}
        if a.exact:  # hzd walk's judgement of this robot (the same function on the same kind of record)
            rb = jax.tree_util.tree_map(lambda x: np.asarray(x)[b], rec)
            sm = summarize(rb, ctl.control_dt, seconds)
            row.update(survived_s=sm["seconds_walked"], velocity_error=sm["velocity_error"],
                       summary={k2: v2 for k2, v2 in sm.items() if k2 not in ("step_velocities", "step_mode")})
            if cmd != "joystick":  # the step-to-step modes of a constant-command run (summarize's step_mode)
                row["step_mode"] = sm["step_mode"]
        results.append(row)
    summary = []
    for ci, combo in enumerate(combos):
        rs = [r for r in results if r["combo"] == ci]
        ok = [r for r in rs if r["survived_s"] >= seconds - 1e-6]
        per = {}
        for r in rs:
            key = r["command"] if r["command"] == "joystick" else f"{r['command'][0]:+.1f},{r['command'][1]:+.1f}"
            per.setdefault(key, []).append([round(r["survived_s"], 2), round(r["velocity_error"], 3)])
        summary.append({**combo, "survived": len(ok), "of": len(rs),
                        "passed": sum(r["velocity_error"] <= PASS_ERROR for r in ok),
                        "mean_survival_s": float(np.mean([r["survived_s"] for r in rs])),
                        "worst_velocity_error_survivors": max([r["velocity_error"] for r in ok], default=float("nan")),
                        "per_command": per})
    summary.sort(key=lambda s: (-s["passed"], -s["survived"], -s["mean_survival_s"], s["worst_velocity_error_survivors"]))
    out = {"device": str(jax.devices()[0]), "jax": jax.__version__, "mujoco": mujoco.__version__,
           "date": time.strftime("%Y-%m-%d"), "library": a.library, "seconds": seconds, "batch": batch,
           "commands": commands, "grid": grid, "seeds": a.seeds, "perturb": a.perturb, "compile_s": t1 - t0, "run_s": t2 - t1,
           "physics_steps_per_s": batch * n_steps * n_sub / (t2 - t1), "exact": a.exact, "plant_damping": plant_damping,
           "ranking": summary}
    if a.exact:
        out["robots"] = results
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out + ".part", "w") as f:
        json.dump(out, f, indent=1)
    os.replace(a.out + ".part", a.out)
    for s in summary[:10]:
        print({k: s[k] for k in names + ["passed", "survived", "of", "mean_survival_s", "worst_velocity_error_survivors"]})
    print(f"batch {batch}, compile {t1 - t0:.1f} s, run {t2 - t1:.1f} s")


if __name__ == "__main__":
    main()
