"""`hzd gaits ...`: build, inspect and plot gait libraries.

    hzd gaits build CONFIG [--workers N] [--ray-address ADDR | --ray-local] [--json]
                                              (every stage: solve, mirror, polish, library file)
    hzd gaits status CONFIG [--json]          (progress of a running or stopped build, read-only)
    hzd gaits polish CONFIG [--tol 0.02] [--max-rounds 4] [--tries 2] [--json]
                                              (the polish stage alone: re-solve gaits continuation
                                              left on a worse optimum)
    hzd gaits info LIBRARY [--json]           (solver statistics, smoothness, certificates)
    hzd gaits certify LIBRARY [--out LIBRARY2] [--only nlp,closed_loop,stability,decay] [--gaits N] [--missing]
                              [--seconds 20] [--off-grid N] [--check-mujoco K] [--json]
    hzd gaits plot LIBRARY --out DIR [--domain 0|1] [--json]

`build` runs every stage of the config (hzd_jax.gaitbuild.build): continuation solves (of the
vy >= 0 half, its mirror images at vy < 0 and then the rest with `mirror: true`), the polish
stage (with `polish:`) and the library file, which records the command, code version and wall
time. It resumes an interrupted build of the same config (per-gait files in the build
directory); it exits 0 when every gait converged, 1 when some failed, 130 on Ctrl-C.
`polish` runs the polish stage alone (on a build whose config has no `polish:`, or again).
"""

from __future__ import annotations

import shlex
import sys


def _load_config(path):
    """The build config; first a strict YAML check (empty file, duplicated key: errors)."""
    from hzd_jax.gaitbuild.config import load_config
    from hzd_jax.strict_yaml import check_file

    check_file(path)
    return load_config(path)


def _cmd_build(args) -> int:
    from ._output import emit
    from hzd_jax.gaitbuild.build import build
    from hzd_jax.gaitlib.summary import format_summary

    cfg = _load_config(args.config)
    if args.workers is not None and args.workers < 0:
        raise ValueError(f"--workers: expected an integer >= 0, got {args.workers}")
    opts = ((["--workers", str(args.workers)] if args.workers is not None else [])
            + (["--ray-address", args.ray_address] if args.ray_address else [])
            + (["--ray-local"] if args.ray_local else []))
    try:
        s = build(cfg, workers=args.workers, ray_address=args.ray_address, use_ray=args.ray_local,
                  progress=lambda m: print(m, file=sys.stderr, flush=True),
                  command=shlex.join(["hzd", "gaits", "build", args.config, *opts]))
    except KeyboardInterrupt:
        print(f"hzd gaits build: interrupted; run the same command again to resume "
              f"(solved gaits are kept in {cfg.resolved_build_dir})", file=sys.stderr)
        return 130
    human = format_summary(s)
    if "polish" in s:
        human += "\n" + _polish_line(s["polish"])
    emit(s, args.json, human)
    return 0 if s["solved"] == s["count"] else 1


def _polish_line(p: dict) -> str:
    return "polish: " + (", ".join(
        f"({r['vx']:+.2f}, {r['vy']:+.2f}) {r['objective_before']:.4f} -> {r['objective_after']:.4f}"
        for r in p["replaced"]) or "no gait replaced") + f"; {p['attempts']} solves, {len(p['outliers_left'])} outliers left"


def _cmd_polish(args) -> int:
    from ._output import emit
    from hzd_jax.gaitbuild.polish import polish
    from hzd_jax.gaitlib.summary import format_summary

    opts = [x for k, v in (("--tol", args.tol), ("--max-rounds", args.max_rounds), ("--tries", args.tries))
            if v is not None for x in (k, str(v))]
    s = polish(_load_config(args.config), tol=args.tol, max_rounds=args.max_rounds, tries=args.tries,
               progress=lambda m: print(m, file=sys.stderr, flush=True),
               command=shlex.join(["hzd", "gaits", "polish", args.config, *opts]))
    emit(s, args.json, format_summary(s) + "\n" + _polish_line(s["polish"]))
    return 0


def _cmd_status(args) -> int:
    from ._output import emit
    from hzd_jax.gaitbuild.build import progress_report

    s = progress_report(_load_config(args.config))
    med = s["seconds"]["median"]
    human = (f"{s['build_dir']}: {s['solved']}/{s['count']} solved, {len(s['in_flight'])} in flight "
             f"{s['in_flight']}, {len(s['failed'])} failed {s['failed']}, {s['attempts']} attempts; solver seconds "
             f"median {med if med is None else round(med, 1)}")
    emit(s, args.json, human)
    return 0


def _cmd_info(args) -> int:
    from ._output import emit
    from hzd_jax.gaitlib.summary import format_summary, library_file_summary

    from hzd_jax.model import assets

    s = library_file_summary(args.library, assets.file_hash())  # a library of another model: an error
    emit(s, args.json, format_summary(s))
    return 0


def _cmd_certify(args) -> int:
    from hzd_jax.commands._output import emit
    from hzd_jax.gaitlib.summary import format_summary, library_file_summary
    from hzd_jax.lab.certify import STAGES, certify

    only = tuple(x.strip() for x in args.only.split(",") if x.strip()) if args.only else STAGES
    argv = ["hzd", "gaits", "certify", args.library] + [x for k, v in (
        ("--out", args.out), ("--only", args.only), ("--gaits", args.gaits), ("--seconds", args.seconds),
        ("--off-grid", args.off_grid or None), ("--check-mujoco", args.check_mujoco or None), ("--engine", args.engine),
        ("--preset", None if args.preset == "paper" else args.preset), ("--params", args.params))
        if v is not None for x in (k, str(v))] + (["--missing"] if args.missing else [])
    r = certify(args.library, out=args.out, only=only, gaits=args.gaits, seconds=args.seconds, off_grid=args.off_grid,
                engine=args.engine, chunk=args.chunk, check_mujoco=args.check_mujoco, eps=args.eps,
                missing=args.missing, progress=lambda m: print(m, file=sys.stderr, flush=True), command=shlex.join(argv),
                preset=args.preset, params_file=args.params)
    s = library_file_summary(r["out"])
    r["summary"] = {k: s[k] for k in ("smoothness", "certificates")}
    emit(r, args.json, format_summary(s) + f"\nwrote {r['out']} ({r['wall_seconds']:.0f} s)")
    cert = s["certificates"]
    ok = all(c.get("walked", 1) == c.get("checked", 1) for c in [cert.get("closed_loop") or {}]) and \
        all(c.get("stable", 1) == c.get("checked", 1) for c in [cert.get("stability") or {}])
    return 0 if ok else 1


def _cmd_plot(args) -> int:
    from . import _checks
    from ._output import emit

    _checks.out_dir(args.out)
    from hzd_jax.gaitlib.plots import plot_library
    from hzd_jax.model import assets

    s = plot_library(args.library, args.out, domain=args.domain, model_hash=assets.file_hash())
    emit(s, args.json, "wrote " + ", ".join(s["files"]))
    return 0


def register(subparsers) -> None:
    g = subparsers.add_parser("gaits", help="gait libraries: build, info, plot").add_subparsers(
        dest="gaits_command", required=True)

    a = g.add_parser("build", help="build (or resume) a gait library from a config file: every stage "
                                   "(solve, mirror, polish, assemble) in one command")
    a.add_argument("config", help="YAML build config, e.g. configs/gait_library.yaml (the shipped library)")
    a.add_argument("--workers", type=int, default=None,
                   help="solver processes (default: the config's, else one per core; 0: in this process)")
    r = a.add_mutually_exclusive_group()
    r.add_argument("--ray-address", default=None, help="distribute over a Ray cluster (ray.init(address=...))")
    r.add_argument("--ray-local", action="store_true", help="use a local Ray runtime with --workers CPUs")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_build)

    a = g.add_parser("polish", help="the polish stage of a build alone: re-solve the gaits whose objective is "
                                    "an outlier among its neighbours' (a worse local optimum), then reassemble "
                                    "the library (`build` runs it when the config has `polish:`)")
    a.add_argument("config", help="YAML build config of a finished build")
    a.add_argument("--tol", type=float, default=None,
                   help="relative objective excess over the neighbours' prediction that marks an outlier "
                        "(default: the config's polish.tol, else 0.02)")
    a.add_argument("--max-rounds", type=int, default=None,
                   help="rounds of outlier detection and re-solving (default: the config's, else 4)")
    a.add_argument("--tries", type=int, default=None,
                   help="warm starts (neighbours) per outlier and round (default: the config's, else 2)")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_polish)

    a = g.add_parser("status", help="progress of a (running or stopped) build of a config, read-only")
    a.add_argument("config", help="YAML build config")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_status)

    a = g.add_parser("info", help="grid, converged count and solver statistics of a library file")
    a.add_argument("library", help="library file (.npz)")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_info)

    a = g.add_parser("certify", help="(re)compute a library file's per-gait certificates: NLP and inverse dynamics, "
                                     "closed-loop walking, orbital stability (Poincare map and its decay oracle); written into the file")
    a.add_argument("library", help="library file (.npz), built here or elsewhere")
    a.add_argument("--out", default=None, help="write the certified library here (default: rewrite LIBRARY in place)")
    a.add_argument("--only", default=None, help="comma-separated stages among nlp,closed_loop,stability,decay (default all; "
                   "stability and decay run closed_loop too: their orbit comes from that run)")
    a.add_argument("--gaits", type=int, default=None, help="certify N gaits spread over the grid (default: every solved gait)")
    a.add_argument("--missing", action="store_true", help="only the gaits without the stages' certificates "
                   "(resumes a killed run; the file's settings must match this run's)")
    a.add_argument("--seconds", type=float, default=20.0, help="closed-loop (and off-grid) run length [s]")
    a.add_argument("--off-grid", type=int, default=0, help="also walk N random commands inside the grid's box")
    a.add_argument("--check-mujoco", type=int, default=0,
                   help="recompute the spectral radius of K gaits with MuJoCo C (one by one, slow: minutes per gait)")
    a.add_argument("--engine", choices=("mjx", "mujoco"), default="mjx", help="rollout engine (mujoco: one by one)")
    a.add_argument("--chunk", type=int, default=4096, help="MJX robots per batched call")
    a.add_argument("--eps", type=float, default=1e-2, help="finite-difference step of the Poincare map (positions; "
                   "velocities 5x)")
    a.add_argument("--preset", default="paper", help="the walking controller's named parameter set "
                   "(hzd_jax.control.controller.PRESETS; default paper)")
    a.add_argument("--params", default=None, help="parameter file applied on top of the preset (JSON {\"params\": ...})")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_certify)

    a = g.add_parser("plot", help="the paper's Fig. 4 and Fig. 5 for a library file (and its certificates)")
    a.add_argument("library", help="library file (.npz)")
    a.add_argument("--out", required=True, help="output folder")
    a.add_argument("--domain", type=int, choices=(0, 1), default=0, help="stance domain: 0 left, 1 right")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_plot)
