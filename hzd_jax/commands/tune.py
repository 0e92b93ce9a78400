"""`hzd tune CONFIG --out TUNE_DIR [--resume] [--json]`: gain tuning from the command line.

The same from Python: hzd_jax.tune.tune(config, evaluate, out_dir). The CLI passes the lab's evaluate
(and its presets); see hzd_jax/tune/README.md.
"""

from __future__ import annotations


def run_tune_command(config_path, out_dir, resume: bool, json_out: bool, evaluate, presets=None,
                     progress: bool = True) -> int:
    """Load the config, tune, print a human summary and (json_out) the JSON summary as the last line.
    Raises ConfigError / TuneError (one-line messages) for the CLI to print."""
    from ..cli import emit
    from ..tune import load_config, tune

    cfg = load_config(config_path)
    r = tune(cfg, evaluate, out_dir, resume=resume, progress=progress, presets=presets, config_path=str(config_path))
    s = r.summary()
    sv, bv = r.start_validation, r.best_validation
    human = (f"{cfg.name}: {r.iterations} iterations, {r.rollouts} rollouts, {r.seconds:.1f} s; validation survival "
             f"{sv['survival']:.1%} at the start, {bv['survival']:.1%} at the best (iteration {r.best_iteration}; "
             f"objective {sv['objective']:.4f} -> {bv['objective']:.4f}); best parameters in {r.files['best_params']}, "
             f"report {r.files['report']}")
    emit(s, json_out, human)
    return 0
