"""`hzd gait optimize`: one HZD gait with CasADi + IPOPT."""

from __future__ import annotations

from pathlib import Path


def _explain(stats: dict, vx: float, vy: float) -> str:
    s = stats["status"]
    if s in ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility"):
        return (f"IPOPT found no gait at (vx, vy) = ({vx}, {vy}) m/s that satisfies the model and Table I "
                f"(status {s}, constraint violation {stats['max_constraint_violation']:.2e}): the request is "
                "probably beyond what the robot can do with 0.4 s steps.")
    if s in ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded") \
            and stats["max_constraint_violation"] > 1e-3:
        return (f"IPOPT found no feasible gait at (vx, vy) = ({vx}, {vy}) m/s within its limit (status {s}, "
                f"constraint violation still {stats['max_constraint_violation']:.2e}): the request is probably "
                "beyond what the robot can do with 0.4 s steps and Table I.")
    if s in ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded"):
        return (f"IPOPT stopped before converging at (vx, vy) = ({vx}, {vy}) m/s (status {s}, constraint "
                f"violation {stats['max_constraint_violation']:.2e}); try a warm start from a neighbouring gait.")
    return f"IPOPT did not converge at (vx, vy) = ({vx}, {vy}) m/s (status {s})."


def _cmd_optimize(args) -> int:
    from . import _checks
    from ._output import emit

    _checks.number(args.vx, "--vx", what="a speed [m/s]")
    _checks.number(args.vy, "--vy", what="a speed [m/s]")
    _checks.positive_int(args.max_iter, "--max-iter")
    _checks.number(args.max_seconds, "--max-seconds", 0.0, 1e6, low_open=True, what="a wall-time limit [s]")
    _checks.out_file(args.out)  # before the solve (minutes), not after it
    from ..gait.optimize import solve_gait
    from ..gaitlib.record import GaitRecord

    warm = GaitRecord.load(args.warm_start) if args.warm_start else None
    opts = {"ipopt.max_iter": args.max_iter, "ipopt.max_wall_time": args.max_seconds}
    rec = solve_gait(args.vx, args.vy, warm_start=warm, options=opts)
    s = {k: v for k, v in rec.stats.items() if k != "violation_by_group"}
    s["vx"], s["vy"] = args.vx, args.vy
    if rec.stats["success"]:
        rec.save(args.out)
        s["out"] = str(Path(args.out))
        human = (f"gait ({args.vx}, {args.vy}) m/s: {s['status']} in {s['iterations']} iterations, "
                 f"{s['seconds']:.1f} s, objective {s['objective']:.4f}, max constraint violation "
                 f"{s['max_constraint_violation']:.1e}, MuJoCo torque residual {s['dynamics_residual_mujoco']:.1e} "
                 f"of the limit -> {args.out}")
        emit(s, args.json, human)
        return 0
    s["out"] = None
    s["explanation"] = _explain(rec.stats, args.vx, args.vy)
    emit(s, args.json, s["explanation"] + " No gait file written.")
    return 1


def _cmd_plot(args) -> int:
    from . import _checks
    from ._output import emit

    _checks.out_dir(args.out)
    from ..gait.plots import plot_gait
    from ..gaitlib.record import GaitRecord

    files = plot_gait(GaitRecord.load(args.gait), args.out)
    emit({"files": [str(f) for f in files]}, args.json, "\n".join(f"wrote {f}" for f in files))
    return 0


def register(sub) -> None:
    g = sub.add_parser("gait", help="HZD gait optimization (CasADi + IPOPT)").add_subparsers(dest="gait_command", required=True)
    a = g.add_parser("optimize", help="optimize one periodic walking gait at (vx, vy)")
    a.add_argument("--vx", type=float, required=True, help="average forward step velocity [m/s]")
    a.add_argument("--vy", type=float, required=True, help="average lateral step velocity [m/s]")
    a.add_argument("--warm-start", help="gait file to start from (a neighbour in speed)")
    a.add_argument("--out", required=True, help="gait file to write (.npz), only on success")
    a.add_argument("--max-iter", type=int, default=1000, help="IPOPT iteration limit")
    a.add_argument("--max-seconds", type=float, default=900.0, help="IPOPT wall-time limit [s]")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_optimize)
    a = g.add_parser("plot", help="plot a gait's outputs and torques over the step")
    a.add_argument("gait", help="gait file (.npz)")
    a.add_argument("--out", required=True, help="output folder for the PNGs")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_plot)
