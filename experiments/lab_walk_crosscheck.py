"""The lab's walking rollout (batched MJX, float32) against `hzd walk --engine mujoco` (the same
controller jitted, physics in MuJoCo C) for the nominal robot: same gait file, same command, start
at the gait's x0, no perturbation. Checks the lab's wiring of the walking controller (initial
state, v_bar, command, gains), not whether the robot walks.

    python -m experiments.lab_walk_crosscheck [--gait PATH] [--vx 0.5] [--seconds 2.0] [--out FILE.json]

The lab's joint-limit failure is switched off here (margin 1 rad) so both runs go to the fall.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> dict:
    a = argparse.ArgumentParser()
    a.add_argument("--gait", default="gaits/single/gait_vx+0.50_vy+0.00.npz")
    a.add_argument("--vx", type=float, default=0.5)
    a.add_argument("--vy", type=float, default=0.0)
    a.add_argument("--seconds", type=float, default=2.0)
    a.add_argument("--out", default=None)
    args = a.parse_args(argv)

    from hzd_jax.lab import config, rollout, sweep

    sweep.setup_jax()
    from hzd_jax.commands.walk import walk
    from hzd_jax.model import spec

    cfg = config.from_dict({
        "name": "lab_walk_crosscheck", "duration": args.seconds, "chunk_size": 1, "record_hz": 1000,
        "controller": {"kind": "walking", "library": str(Path(args.gait).resolve())},
        "failure": {"joint_limit_margin": 1.0},
        "fixed": {"command.vx": args.vx, "command.vy": args.vy}})
    t0 = time.perf_counter()
    g = sweep._Group(cfg, "plane")
    ss = sweep.samples(cfg)
    mx, in_axes, dxb, robot, mass = g.inputs([0], ss, sweep.seeds(cfg)["noise"])
    met, traj = g(mx, in_axes, dxb, robot)
    t_lab = time.perf_counter() - t0
    q_lab = np.asarray(traj.qpos[0], float)  # (n, 23): state after control step k
    fail_lab = float(met.fail_time[0]) if not bool(met.alive[0]) else None
    cause_lab = rollout.CAUSES[int(met.cause[0])]

    t0 = time.perf_counter()
    summ, rec, _ = walk(args.vx, args.vy, args.seconds, library=args.gait, engine="mujoco")
    t_c = time.perf_counter() - t0
    q_c = np.asarray(rec.qpos, float)
    n = min(len(q_c), len(q_lab))
    dev = np.linalg.norm(q_lab[:n, :3] - q_c[:n, :3], axis=1)
    at = {f"{t:.1f}s": float(dev[int(round(t * 1000)) - 1]) for t in (0.1, 0.2, 0.4, 0.8, 1.2) if t * 1000 <= n}

    def foot_over_limit(q):
        from hzd_jax.model import assets

        m = assets.load_model("flat")
        hits = {}
        for side in spec.SIDES:
            j = m.joint(f"{side}_foot")
            lo, hi = m.jnt_range[j.id]
            over = np.maximum(lo - q[:, j.qposadr[0]], q[:, j.qposadr[0]] - hi)
            k = np.nonzero(over > 0.05)[0]
            hits[side] = float((k[0] + 1) * 1e-3) if len(k) else None
        return hits

    out = {
        "gait": args.gait, "command": [args.vx, args.vy], "seconds": args.seconds,
        "lab": {"fail_time": fail_lab, "cause": cause_lab, "steps": int(met.steps[0]),
                "foot_joint_beyond_limit_by_0.05_rad_at": foot_over_limit(q_lab), "wall_s": t_lab},
        "mujoco_c": {"seconds_walked": summ.get("seconds_walked"), "survived": summ.get("survived"),
                     "foot_joint_beyond_limit_by_0.05_rad_at": foot_over_limit(q_c), "wall_s": t_c},
        "pelvis_position_difference_m": at,
        "pelvis_position_difference_max_m_first_0.5s": float(dev[:min(n, 500)].max()),
    }
    print(json.dumps(out, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
