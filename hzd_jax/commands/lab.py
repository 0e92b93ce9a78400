"""`hzd sweep`, `hzd report`, `hzd render`: the robustness lab from the command line.

    hzd sweep CONFIG --out RUN_DIR [--resume] [--library PATH] [--ray-address ADDR] [--json]
    hzd report RUN_DIR [--no-video] [--json]
    hzd render RUN_DIR [--which worst|median|best] [--json]

The same from Python: hzd_jax.lab.sweep.run_sweep, hzd_jax.lab.report.make_report,
hzd_jax.lab.render.render_rollout.
"""

from __future__ import annotations


# before jax is imported: the XLA CPU settings of docs/pitfalls.md. (MUJOCO_GL is not set here: where the
# EGL library is missing, mujoco then fails to import; hzd_jax.lab.render picks a backend itself.)
from ..xla_flags import use_cpu_flags

use_cpu_flags()


def _cmd_sweep(args) -> int:
    from . import _checks
    from ._output import emit

    _checks.out_dir(args.out)
    from ..lab.config import load_config
    from ..lab.sweep import run_sweep

    cfg = load_config(args.config)
    if args.library:
        from ..lab.config import with_library

        cfg = with_library(cfg, args.library, f"{args.config}: --library")
    if args.params:
        from ..lab.config import with_params_file

        cfg = with_params_file(cfg, args.params, f"{args.config}: --params")
    s = run_sweep(cfg, args.out, resume=args.resume, progress=not args.no_progress, config_path=str(args.config),
                  ray_address=args.ray_address)
    rate = s["rollouts_per_s"]
    human = (f"{cfg.name}: {s['rollouts']} rollouts, survival {s['survival_rate']:.1%}, causes {s['causes']}, "
             f"{s['seconds']:.1f} s ({s['chunks_run']} chunks run, {s['chunks_skipped']} skipped; "
             f"compile {sum(s['compile_seconds'].values()):.1f} s; "
             + (f"{rate:.2f} rollouts/s, {s['physics_steps_per_s']:.0f} physics steps/s" if rate else "nothing to run")
             + f"); results in {s['results']}")
    emit(s, args.json, human)
    return 0


def _cmd_report(args) -> int:
    from ._output import emit
    from ..lab.report import make_report

    s = make_report(args.run_dir, render=not args.no_video)
    human = f"wrote {s['report']} ({s['bytes'] / 1e6:.1f} MB, {len(s['pngs'])} PNGs, videos {s['videos']})"
    from ..lab.report import tolerated_text

    for e in s["envelope"]:
        human += f"\n{e['factor']}: tolerated {tolerated_text(e)} {e['unit']} (base {e['base']})"
    if s["render_error"]:
        human += f"\nno video: {s['render_error']}"
    emit(s, args.json, human)
    return 0


def _cmd_render(args) -> int:
    from ._output import emit
    from ..lab.render import render_rollout

    s = render_rollout(args.run_dir, args.which)
    emit(s, args.json, f"rendered rollout {s['rollout']} ({args.which}): {s['gif']}, {s['tiles']}")
    return 0


def register(sub) -> None:
    a = sub.add_parser("sweep", help="run a robustness sweep (batched MJX rollouts) from a config file")
    a.add_argument("config", help="sweep config (.yaml, .toml or .json; see configs/)")
    a.add_argument("--out", required=True, help="run directory (results, trajectories, provenance)")
    a.add_argument("--resume", action="store_true", help="continue an interrupted run: skip finished chunks")
    a.add_argument("--library", metavar="PATH",
                   help="gait library or single gait .npz for the walking controller (overrides controller.library; "
                        "relative to the working directory; recorded in RUN_DIR/config.json, so --resume needs it again)")
    a.add_argument("--params", metavar="FILE", help="parameter file for the walking controller (controller.params_file; "
                   "e.g. hzd tune's best_params.json)")
    a.add_argument("--ray-address", metavar="ADDR",
                   help="run the chunks on the workers of a Ray cluster (e.g. auto, HOST:6379; 'local': a Ray runtime "
                        "on this machine); RUN_DIR must be on a file system all nodes share")
    a.add_argument("--no-progress", action="store_true", help="no progress bar")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_sweep)

    a = sub.add_parser("report", help="write the HTML report (and PNGs, video) of a sweep run")
    a.add_argument("run_dir", help="run directory of `hzd sweep`")
    a.add_argument("--no-video", action="store_true", help="skip rendering the worst/best rollouts")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_report)

    a = sub.add_parser("render", help="render a stored rollout of a sweep run (GIF + tiles) headless")
    a.add_argument("run_dir", help="run directory of `hzd sweep`")
    a.add_argument("--which", choices=("worst", "median", "best"), default="worst")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_render)
