"""The `hzd` command line. Every subcommand takes --json: a machine-readable
summary is then printed as the last line of standard output.

    hzd model info [--json]
    hzd model build --urdf PATH [--out DIR] [--json]
    hzd stand [--seconds S] [--engine mjx|mujoco] [--json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .commands._output import emit, run_reporting


# ----------------------------------------------------------------- model
def model_info() -> dict:
    """Facts of the shipped model (the `hzd model info` summary)."""
    import mujoco
    import numpy as np

    from .model import assets, spec

    m = assets.load_model("flat")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    tids = [m.tendon(f"{s}_achilles").id for s in spec.SIDES]
    springs = {}
    for j in spec.SPRING_JOINTS:
        jid = m.joint(f"left_{j}").id
        springs[j] = {"stiffness": float(m.jnt_stiffness[jid]), "damping": float(m.dof_damping[m.jnt_dofadr[jid]])}
    robot_bodies = [b for b in range(1, m.nbody)]
    return {
        "model_file": str(assets.robot_path()),
        "model_hash": assets.file_hash(),
        "nq": int(m.nq),
        "nv": int(m.nv),
        "nu": int(m.nu),
        "mass": float(sum(m.body_mass[b] for b in robot_bodies)),
        "springs": springs,
        "gear": {a: float(m.actuator_gear[m.actuator(f"left_{a}").id, 0]) for a in spec.ACTUATED_JOINTS},
        "motor_torque_limit": {a: float(m.actuator_ctrlrange[m.actuator(f"left_{a}").id, 1]) for a in spec.ACTUATED_JOINTS},
        "armature": {a: float(m.dof_armature[m.jnt_dofadr[m.joint(f"left_{a}").id]]) for a in spec.ACTUATED_JOINTS},
        "constraint_residual": float(np.abs(d.ten_length[tids] - spec.ACHILLES_LENGTH).max()),
        "timestep": float(m.opt.timestep),
        "solver_iterations": int(m.opt.iterations),
        "ls_iterations": int(m.opt.ls_iterations),
        "stand_pelvis_height": float(m.key("stand").qpos[2]),
        "contacts": [m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g]],
    }


def _cmd_model_info(args) -> int:
    s = model_info()
    human = "\n".join(f"{k:>22}: {v}" for k, v in s.items())
    emit(s, args.json, human)
    return 0


def _cmd_model_build(args) -> int:
    from .model import build

    from .commands import _checks

    urdf = Path(args.urdf)
    if args.out:
        _checks.out_dir(args.out)
    if not urdf.exists():
        print(f"hzd model build: URDF not found: {urdf}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(__file__).resolve().parents[1] / "models"
    s = build.write_model(urdf, out)
    emit(s, args.json, f"wrote {s['path']}")
    return 0


# ----------------------------------------------------------------- stand
def stand(seconds: float = 2.0, engine: str = "mjx") -> dict:
    """Drop the standing robot from its keyframe and hold it (the `hzd stand` summary)."""
    from .control.stand import stand as run_stand
    from .lab.sweep import setup_jax
    from .model import assets

    setup_jax()
    m = assets.load_model("flat")
    s = run_stand(m, seconds, engine)
    s["steps_per_second"] = seconds / m.opt.timestep / s["wall_seconds"]
    return s


def _cmd_stand(args) -> int:
    from .commands import _checks

    _checks.seconds(args.seconds)
    s = stand(args.seconds, args.engine)
    human = (f"{s['engine']}: {'stood' if s['survived'] else 'FELL'} for {s['seconds']} s; pelvis height min "
             f"{s['pelvis_height_min']:.4f} m, achilles residual max {s['constraint_residual_max'] * 1e3:.3f} mm, "
             f"{s['steps_per_second']:.0f} physics steps/s")
    emit(s, args.json, human)
    return 0 if s["survived"] else 1


# ----------------------------------------------------------------- parser
class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line (`hzd walk: error: argument --vx: ...`), exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hzd", description="hzd_jax: compliant HZD walking for Cassie, gait library and robustness lab")
    sub = p.add_subparsers(dest="command", required=True)

    pm = sub.add_parser("model", help="the Cassie model").add_subparsers(dest="model_command", required=True)
    a = pm.add_parser("info", help="facts of the shipped model")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_model_info)
    a = pm.add_parser("build", help="regenerate models/cassie.xml from the paper's URDF")
    a.add_argument("--urdf", required=True, help="path of cassie_v4.urdf")
    a.add_argument("--out", help="output folder (default: the repository's models/)")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_model_build)

    a = sub.add_parser("stand", help="drop the robot from its standing keyframe under a joint PD hold")
    a.add_argument("--seconds", type=float, default=2.0, help="simulated time [s]")
    a.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_stand)

    # further subcommands live in hzd_jax/commands/<name>.py, each with register(subparsers)
    import importlib
    import pkgutil

    from . import commands

    for mod in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if mod.name.startswith("_"):  # helpers (_output, _checks), not subcommands
            continue
        importlib.import_module(f"{commands.__name__}.{mod.name}").register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_reporting(args.func, args)  # bad input (hzd_jax.errors): one clear line, no traceback


if __name__ == "__main__":
    sys.exit(main())
