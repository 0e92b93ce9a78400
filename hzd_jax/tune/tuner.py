"""The tuning loop: ES gradient estimates fed to an optax optimizer, validation on held-out draws,
atomic per-iteration checkpoints and resume.

    result = tune(load_config("configs/tune_robust_cpu.yaml"), evaluate, "runs/tune", resume=True)

`evaluate` is the seam to the lab (one batched call per iteration):

    evaluate(candidates: dict[str, np.ndarray], *, seed: int, n_perturbations: int, horizon: float)
        -> dict[str, np.ndarray]
    candidates: parameter name -> (C,) natural values, one entry per candidate;
    returns (C, n_perturbations) arrays 'survived' (bool), 'time_frac' (time survived / horizon [-]),
    'vel_rmse' [m/s], 'torque_rms' [N m], 'cot' [-]; every candidate of a call sees the same
    n_perturbations draws, determined by seed.

TUNE_DIR:
    config.yaml        the resolved config (start values, sweep and start file contents); resume compares it
    checkpoint.npz     after every iteration: iteration, z, the optax state's leaves, the log rows, the best
                       so far (the source of truth; the files below are derived from it)
    log.parquet        one row per iteration (row `iterations` holds the final validation)
    best_params.json   the best parameters by validation objective, in the format `start:` accepts
    report.html, learning_curves.png, params.png

Iteration k evaluates the mean z_k and its 2 * pairs antithetic candidates on the training draws of
`es.train_seed(seed, k)`; the noise of iteration k is `es.noise(seed, k, ...)`. Both are pure functions
of (seed, k), so a resumed run repeats an uninterrupted one exactly.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ..lab.sweep import atomic_write_bytes, read_table, table_path, write_table

from . import es
from .config import METRIC_SIGN, TuneConfig, build_optimizer, load_config, resolved, schedule_of, start_values
from .params import ParamSpace

#: Version of checkpoint.npz.
CHECKPOINT_FORMAT = 1
#: Metrics every evaluate call returns, each (C, n_perturbations).
METRICS = tuple(METRIC_SIGN)

Evaluate = Callable[..., Mapping[str, np.ndarray]]


class TuneError(ValueError):
    """A tuning run cannot start or continue (non-empty TUNE_DIR, changed config, bad evaluate output)."""


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """The outcome of a (possibly resumed) run.

    best_iteration: the iteration whose mean scored the best validation objective;
    best_params / start_params / final_params: name -> natural value;
    best_validation / start_validation / final_validation: objective, survival, time_frac on the validation draws;
    seconds: wall time of all sessions of the run; rollouts: rollouts evaluated (training + validation).
    """

    out_dir: Path
    iterations: int
    best_iteration: int
    best_params: dict
    best_validation: dict
    start_params: dict
    start_validation: dict
    final_params: dict
    final_validation: dict
    seconds: float
    rollouts: int
    files: dict

    def summary(self) -> dict:
        d = dataclasses.asdict(self)
        d["out_dir"] = str(self.out_dir)
        d["files"] = {k: str(v) for k, v in self.files.items()}
        return d


# ------------------------------------------------------------------ objective
def check_metrics(m: Mapping, n_candidates: int, n_draws: int, objective) -> dict[str, np.ndarray]:
    """evaluate's output as float arrays of shape (C, K); TuneError naming the bad key."""
    out = {}
    for k in METRICS:
        if k not in m:
            raise TuneError(f"evaluate returned no {k!r} (keys {sorted(m)}); expected {list(METRICS)}")
        a = np.asarray(m[k], np.float64)
        if a.shape != (n_candidates, n_draws):
            raise TuneError(f"evaluate returned {k!r} of shape {a.shape}, expected {(n_candidates, n_draws)}")
        if k in ("survived", "time_frac") or getattr(objective, k) > 0:
            if not np.all(np.isfinite(a)):
                raise TuneError(f"evaluate returned non-finite {k!r} ({int((~np.isfinite(a)).sum())} entries); "
                                "the objective needs finite values")
        out[k] = a
    return out


def fitness(m: Mapping[str, np.ndarray], objective) -> np.ndarray:
    """(C,) fitness: the mean over draws of sum_k sign_k w_k metric_k (higher is better)."""
    f = 0.0
    for k, sign in METRIC_SIGN.items():
        w = getattr(objective, k)
        if w > 0:
            f = f + sign * w * m[k]
    return np.mean(f, axis=-1)


def _summary(m: dict, objective, c: int) -> dict:
    """Objective and survival of candidate c."""
    sub = {k: v[c:c + 1] for k, v in m.items()}
    return {"objective": float(fitness(sub, objective)[0]), "survival": float(np.mean(m["survived"][c])),
            "time_frac": float(np.mean(m["time_frac"][c]))}


# ------------------------------------------------------------------ files
def write_json(path: Path, obj) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def write_log(path: Path, rows: list[dict]) -> Path:
    """The per-iteration log as a table (hzd_jax.lab.sweep.write_table: Parquet, or .npz without pyarrow)."""
    cols = {k: np.asarray([r[k] for r in rows]) for k in rows[0]} if rows else {"iteration": np.zeros(0, int)}
    write_table(path, cols)
    return path


def read_log(path: Path) -> dict[str, np.ndarray]:
    """The log table as column name -> array."""
    return read_table(path)


def _save_checkpoint(path: Path, state: dict, opt_state) -> None:
    import jax

    from ..gaitlib.record import atomic_savez

    leaves = jax.tree_util.tree_leaves(opt_state)
    arrays = {f"opt_{i:03d}": np.asarray(a) for i, a in enumerate(leaves)}
    arrays["z"] = np.asarray(state["z"])
    arrays["best_z"] = np.asarray(state["best_z"])
    meta = {k: v for k, v in state.items() if k not in ("z", "best_z")}
    meta["format"] = CHECKPOINT_FORMAT
    meta["n_opt_leaves"] = len(leaves)
    arrays["meta"] = np.array(json.dumps(meta))
    atomic_savez(path, arrays)


def _load_checkpoint(path: Path, opt_template):
    import jax
    import jax.numpy as jnp

    with np.load(path, allow_pickle=False) as zf:
        meta = json.loads(str(zf["meta"]))
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise TuneError(f"{path}: checkpoint format {meta.get('format')}, expected {CHECKPOINT_FORMAT}")
        leaves = [jnp.asarray(zf[f"opt_{i:03d}"]) for i in range(meta["n_opt_leaves"])]
        state = dict(meta, z=jnp.asarray(zf["z"]), best_z=np.asarray(zf["best_z"]))
    treedef = jax.tree_util.tree_structure(opt_template)
    if treedef.num_leaves != len(leaves):
        raise TuneError(f"{path}: the optimizer state has {len(leaves)} leaves, this optimizer {treedef.num_leaves}")
    return state, jax.tree_util.tree_unflatten(treedef, leaves)


def _dump_yaml(obj) -> bytes:
    import yaml

    return yaml.safe_dump(obj, sort_keys=False, default_flow_style=None, width=120).encode()


def _diff_keys(old, new, prefix="") -> list[str]:
    """Dotted keys where two nested mappings differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            out += _diff_keys(old.get(k, "<missing>"), new.get(k, "<missing>"), f"{prefix}{k}.")
        return out
    return [] if old == new else [prefix.rstrip(".")]


# ------------------------------------------------------------------ the loop
def _param_file(space: ParamSpace, x: np.ndarray, base: str, file_params: dict, meta: dict) -> dict:
    return {"preset_of": base, "params": {**file_params, **{n: float(v) for n, v in zip(space.names, x)}},
            "meta": meta}


def tune(config: TuneConfig | str | Path, evaluate: Evaluate, out_dir: str | Path, resume: bool = False,
         progress: bool = True, presets=None, config_path: str | None = None) -> TuneResult:
    """Run (or resume) a tuning run into out_dir (see the module docstring).

    config: a TuneConfig or the path of a tune config file; evaluate: the lab seam; presets: the lab's
    preset values (see config.start_values); config_path: the file name in error messages.
    """
    import jax.numpy as jnp
    import optax

    if not isinstance(config, TuneConfig):
        config_path = config_path or str(config)
        config = load_config(config)
    cfg, where = config, config_path or "<config>"
    opt_cfg, val_cfg, obj = cfg.optimizer, cfg.validation, cfg.objective
    out_dir = Path(out_dir)
    space = ParamSpace.from_config(cfg)
    x0, base, file_params = start_values(cfg, presets, where)
    res_cfg = resolved(cfg, x0, where)
    seeds = [es.train_seed(opt_cfg.seed, k) for k in range(opt_cfg.iterations)]
    if val_cfg.seed in seeds:
        raise TuneError(f"{where}: key 'validation.seed': {val_cfg.seed} is also the training seed of iteration "
                        f"{seeds.index(val_cfg.seed)}; choose another")
    cfg_file, ckpt_file = out_dir / "config.yaml", out_dir / "checkpoint.npz"
    log_file, best_file = table_path(out_dir / "log"), out_dir / "best_params.json"
    if out_dir.exists() and any(out_dir.iterdir()):
        if not resume:
            raise TuneError(f"tune directory {out_dir} is not empty; pass --resume to continue it or choose another --out")
        if not cfg_file.exists():
            raise TuneError(f"{cfg_file}: missing; {out_dir} is not a tune directory")
        import yaml

        old = yaml.safe_load(cfg_file.read_text())
        if old != res_cfg:
            raise TuneError(f"{cfg_file}: the stored config differs from {where} in keys {_diff_keys(old, res_cfg)}; "
                            "resume needs the same config (or another --out)")
    out_dir.mkdir(parents=True, exist_ok=True)
    for tmp in out_dir.glob(".*.part"):  # half-written files of a killed writer (never read)
        tmp.unlink(missing_ok=True)
    atomic_write_bytes(cfg_file, _dump_yaml(res_cfg))

    opt = build_optimizer(cfg)
    schedule = schedule_of(cfg)
    z0 = jnp.asarray(space.to_z(np.array([x0[n] for n in space.names])), jnp.float32)
    opt_state = opt.init(z0)
    if ckpt_file.exists():
        state, opt_state = _load_checkpoint(ckpt_file, opt_state)
    else:
        state = {"iteration": 0, "z": z0, "finished": False, "rows": [], "elapsed_s": 0.0, "rollouts": 0,
                 "best": None, "best_z": np.asarray(z0),
                 "rng": {"seed": opt_cfg.seed, "noise": "SeedSequence([seed, iteration, 0])",
                         "train_seed": "SeedSequence([seed, iteration, 1]).generate_state(1, uint32)"}}
    n_iter, P, K, sigma = opt_cfg.iterations, opt_cfg.pairs, opt_cfg.perturbations, opt_cfg.sigma
    t_session = time.perf_counter()
    elapsed0 = state["elapsed_s"]

    def validate(x: np.ndarray) -> tuple[dict, int, float]:
        t = time.perf_counter()
        m = evaluate({n: np.array([v]) for n, v in zip(space.names, x)}, seed=val_cfg.seed,
                     n_perturbations=val_cfg.n, horizon=cfg.validation_horizon)
        m = check_metrics(m, 1, val_cfg.n, obj)
        return _summary(m, obj, 0), val_cfg.n, time.perf_counter() - t

    def commit(row: dict, z_next, val: dict | None, x: np.ndarray, next_iteration: int) -> None:
        state["rows"].append(row)
        state["iteration"] = next_iteration
        state["rollouts"] += int(row["rollouts"])
        if val is not None and (state["best"] is None or val["objective"] > state["best"]["objective"]):
            state["best"] = {"iteration": row["iteration"], **val, "params": {n: float(v) for n, v in zip(space.names, x)}}
            state["best_z"] = np.asarray(state["z"])
        state["z"] = z_next
        state["elapsed_s"] = elapsed0 + (time.perf_counter() - t_session)
        _save_checkpoint(ckpt_file, state, opt_state)  # first: the log and best params derive from it
        _write_derived()

    def _write_derived() -> None:
        write_log(log_file, state["rows"])
        if state["best"] is not None:
            b = state["best"]
            meta = {"tuned_by": "hzd tune", "config": cfg.name, "iteration": b["iteration"],
                    "validation": {k: b[k] for k in ("objective", "survival", "time_frac")},
                    "validation_seed": val_cfg.seed, "validation_n": val_cfg.n, "code_version": version}
            write_json(best_file, _param_file(space, np.array([b["params"][n] for n in space.names]), base,
                                              file_params, meta))

    from ..lab.sweep import code_version

    version = code_version()
    bar = None
    if progress and not state["finished"]:
        from tqdm import tqdm

        bar = tqdm(total=n_iter, initial=state["iteration"], unit="it", desc=cfg.name)
    last_val = next((r["val_survival"] for r in reversed(state["rows"]) if not math.isnan(r["val_survival"])), None)
    try:
        for k in range(state["iteration"], n_iter):
            t_it = time.perf_counter()
            z = state["z"]
            eps = es.noise(opt_cfg.seed, k, P, space.dim)
            zs = es.population(np.asarray(z), eps, sigma)
            xs = space.to_natural(zs)
            t_ev = time.perf_counter()
            m = evaluate(space.as_dict(xs), seed=seeds[k], n_perturbations=K, horizon=opt_cfg.horizon)
            m = check_metrics(m, 2 * P + 1, K, obj)
            t_eval = time.perf_counter() - t_ev
            f = fitness(m, obj)
            g = es.loss_gradient(eps, f[:P], f[P:2 * P], sigma)
            n_roll = (2 * P + 1) * K
            val = None
            if k % val_cfg.every == 0:
                val, nv, tv = validate(xs[-1])
                n_roll, t_eval = n_roll + nv, t_eval + tv
            updates, opt_state = opt.update(jnp.asarray(g, z.dtype), opt_state, z)
            z_next = optax.apply_updates(z, updates)
            row = _row(k, space, xs[-1], _summary(m, obj, 2 * P), float(np.mean(f[:2 * P])), g,
                       float(schedule(k)), val, n_roll, time.perf_counter() - t_it, t_eval)
            commit(row, z_next, val, xs[-1], k + 1)
            if val is not None:
                last_val = val["survival"]
            if bar is not None:
                bar.update(1)
                bar.set_postfix({"rollouts/s": f"{row['rollouts_per_s']:.1f}",
                                 "val_survival": "-" if last_val is None else f"{last_val:.0%}"})
        if not state["finished"]:
            t_it = time.perf_counter()
            x = space.to_natural(np.asarray(state["z"]))
            val, nv, tv = validate(x)
            row = _row(n_iter, space, x, None, math.nan, None, math.nan, val, nv, time.perf_counter() - t_it, tv)
            state["finished"] = True
            commit(row, state["z"], val, x, n_iter)
        else:
            _write_derived()
    finally:
        if bar is not None:
            bar.close()
    from .report import make_report

    files = {"config": cfg_file, "checkpoint": ckpt_file, "log": log_file, "best_params": best_file,
             **make_report(out_dir)}
    rows = state["rows"]
    pick = lambda r: {"objective": r["val_objective"], "survival": r["val_survival"], "time_frac": r["val_time_frac"]}  # noqa: E731
    params_of = lambda r: {n: r[f"param.{n}"] for n in space.names}  # noqa: E731
    b = state["best"]
    return TuneResult(out_dir=out_dir, iterations=n_iter, best_iteration=b["iteration"], best_params=b["params"],
                      best_validation={k: b[k] for k in ("objective", "survival", "time_frac")},
                      start_params=params_of(rows[0]), start_validation=pick(rows[0]),
                      final_params=params_of(rows[-1]), final_validation=pick(rows[-1]),
                      seconds=float(state["elapsed_s"]), rollouts=int(state["rollouts"]), files=files)


def _row(k, space, x, train, pop_obj, g, lr, val, n_roll, seconds, t_eval) -> dict:
    nan = math.nan
    row = {"iteration": int(k),
           "train_objective": train["objective"] if train else nan,
           "train_survival": train["survival"] if train else nan,
           "train_time_frac": train["time_frac"] if train else nan,
           "population_objective": pop_obj,
           "grad_norm": float(np.linalg.norm(g)) if g is not None else nan,
           "learning_rate": lr,
           "val_objective": val["objective"] if val else nan,
           "val_survival": val["survival"] if val else nan,
           "val_time_frac": val["time_frac"] if val else nan,
           "rollouts": int(n_roll), "seconds": float(seconds),
           "rollouts_per_s": float(n_roll / t_eval) if t_eval > 0 else nan}
    row.update({f"param.{n}": float(v) for n, v in zip(space.names, x)})
    return row
