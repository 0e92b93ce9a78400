"""`hzd tune CONFIG --out TUNE_DIR [--resume] [--json]`: gain tuning from the command line.

The same from Python: hzd_jax.tune.tune(config, evaluate, out_dir). The CLI passes the lab's evaluate
(and its presets); see hzd_jax/tune/README.md.
"""

from __future__ import annotations


def run_tune_command(config_path, out_dir, resume: bool, json_out: bool, evaluate, presets=None,
                     progress: bool = True, envelope=None) -> int:
    """Load the config, tune, print a human summary and (json_out) the JSON summary as the last line.
    envelope(cfg, out_dir, start_params) -> comparison or None: the start-vs-best envelope run after tuning
    (the lab's run_envelope). Raises ConfigError / TuneError (one-line messages) for the CLI to print."""
    from ._output import emit
    from ..tune import load_config, tune
    from ..tune.report import make_report

    cfg = load_config(config_path)
    r = tune(cfg, evaluate, out_dir, resume=resume, progress=progress, presets=presets, config_path=str(config_path))
    s = r.summary()
    sv, bv = r.start_validation, r.best_validation
    human = (f"{cfg.name}: {r.iterations} iterations, {r.rollouts} rollouts, {r.seconds:.1f} s; validation survival "
             f"{sv['survival']:.1%} at the start, {bv['survival']:.1%} at the best (iteration {r.best_iteration}; "
             f"objective {sv['objective']:.4f} -> {bv['objective']:.4f}); best parameters in {r.files['best_params']}, "
             f"report {r.files['report']}")
    cmp = envelope(cfg, out_dir, r.start_params) if envelope is not None and cfg.envelope is not None else None
    if cmp is not None:
        make_report(out_dir)  # now with the envelope section
        p = cmp["paired"]["best"]
        s["envelope"] = {"survival": {"start": p["survival"][0], "best": p["survival"][1]}, "tolerated": cmp["tolerated"]}
        human += (f"\nenvelope ({cfg.envelope.sweep}, {p['rollouts']} rollouts): survival {p['survival'][0]:.1%} "
                  f"at the start, {p['survival'][1]:.1%} at the best")
    emit(s, json_out, human)
    return 0


def _cmd_tune(args) -> int:
    from ..lab.sweep import setup_jax
    from ..tune import load_config
    from ..tune.lab_eval import LabEvaluator, lab_presets, run_envelope

    setup_jax()
    cfg = load_config(args.config)
    evaluate = LabEvaluator(cfg, str(args.config), ray=args.ray_address)
    progress = not args.no_progress

    def envelope(c, out_dir, start_params):
        return run_envelope(c, out_dir, start_params, str(args.config), progress=progress, ray_address=args.ray_address)

    try:
        return run_tune_command(args.config, args.out, args.resume, args.json, evaluate, presets=lab_presets(),
                                progress=progress, envelope=envelope)
    finally:
        if evaluate.pool is not None:
            evaluate.pool.close()


def register(sub) -> None:
    a = sub.add_parser("tune", help="tune controller parameters for robustness (evolution strategies + optax)")
    a.add_argument("config", help="tune config (.yaml), e.g. configs/tune_robust_cpu.yaml")
    a.add_argument("--out", required=True, help="tune directory (config, log, checkpoints, best_params.json, report)")
    a.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    a.add_argument("--ray-address", metavar="ADDR", help="run each iteration's batches (optimizer.chunk_size rollouts "
                   "each) and the envelope sweeps on the workers of a Ray cluster (auto, HOST:6379; 'local': a Ray "
                   "runtime on this machine); results equal a run in this process")
    a.add_argument("--no-progress", action="store_true", help="no progress bar")
    a.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    a.set_defaults(func=_cmd_tune)
