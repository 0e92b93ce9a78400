"""The tuner's `evaluate` on the lab: candidates x perturbation draws as one batched rollout-engine call.

    evaluate = LabEvaluator(tune_cfg)
    metrics = evaluate(candidates, seed=s, n_perturbations=P, horizon=T)   # (C, P) arrays

Perturbation draw i of a call (i < P), all from `seed`: the random axes of the perturbation
distribution (`perturbations.sweep`'s or the inline `random` section) drawn as a sweep with that seed
draws them; the grid cells and one-factor-at-a-time cases are cycled (cell i mod n_cells); a
`commands` list, when given, is cycled the same way (command i mod n_commands) and replaces
command.vx / vy. Every candidate sees the same P draws (common random numbers) and the same sensor
noise keys. Candidate values are sweep parameters: `controller.*` axes (hzd_jax.lab.axes), e.g.
`controller.kd_scale` or `controller.fp_kd[y]`, or any other swept parameter.

The compiled rollout is kept between calls: every call of one (C, P) pads each scene group's batch to
C x P robots, so a run compiles once per scene group.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..lab import config as lab_config
from ..lab import sweep as lab_sweep
from ..lab.config import ConfigError, param_spec
from ..lab.plant import GROUPS


def base_sweep(tune_cfg, where: str = "<config>") -> dict:
    """The sweep-config mapping behind a tune config's perturbations (its sweep file or the inline sections)."""
    from .config import sweep_content

    content = sweep_content(tune_cfg, where)
    pert = tune_cfg.perturbations
    if content is None:
        content = {k: v for k, v in (("fixed", pert.fixed), ("grid", pert.grid), ("random", pert.random),
                                     ("factors", pert.factors), ("joystick", pert.joystick)) if v}
        content.setdefault("controller", {"kind": "walking"})
    return dict(content)


class LabEvaluator:
    """evaluate(candidates, *, seed, n_perturbations, horizon) -> (C, P) metrics, on the rollout engine.

    controller: a ControllerSpec to tune instead of the config's (see hzd_jax.lab.sweep.run_sweep).
    chunk: rollouts per batched call (default optimizer.chunk_size, else all C x P in one call per scene group).
    ray: a Ray address ('local', 'auto', HOST:PORT) or a lab.sweep.RayPool: the batches run on its workers,
    with the same results as in this process (the same batches of the same width)."""

    def __init__(self, tune_cfg, where: str = "<config>", controller=None, chunk: int | None = None, ray=None):
        self.tune_cfg, self.where, self.controller = tune_cfg, where, controller
        self.chunk = chunk if chunk is not None else tune_cfg.optimizer.chunk_size
        self.pool = lab_sweep.RayPool(ray) if isinstance(ray, str) else ray
        base = base_sweep(tune_cfg, where)
        base.pop("name", None)
        kind = (base.get("controller") or {}).get("kind", "stand")
        self.names = list(tune_cfg.params)
        # the start's preset and the start file's other values hold for every candidate, as fixed values on the
        # paper's parameters: a tuned name replaces the preset's value (a tuned scale the preset's scale), as in
        # the parameter file the run writes (lab.controller.read_params_file), so best_params.json walks what was
        # evaluated; a value the perturbations set or draw is theirs, as when the preset lay beneath their axes
        from ..lab.controller import preset_overrides
        from .config import start_file

        pf = start_file(tune_cfg, where)
        preset = pf.preset_of if pf is not None else tune_cfg.start
        start = {**preset_overrides(preset, f"{where}: key 'start'"), **(pf.params if pf is not None else {})}
        perturbed = {}  # name -> the perturbations' section that sets or draws it (the first one)
        for section in ("fixed", "grid", "factors"):
            for k in base.get(section) or {}:
                perturbed.setdefault(k, section)
        for k in (base.get("random") or {}).get("axes") or {}:
            perturbed.setdefault(k, "random")
        self.start_fixed = {k: v for k, v in start.items() if k not in self.names and k not in perturbed}
        self.base = base
        for name in self.names:
            try:
                param_spec(name, kind)
            except KeyError:
                raise ConfigError(f"{where}: key 'params.{name}': not a sweep parameter; expected one of "
                                  f"{sorted(lab_config.PARAMS)} or controller.<field>[<element>] / "
                                  "controller.<field>_scale") from None
            except ValueError as e:
                raise ConfigError(f"{where}: key 'params.{name}': {e}") from None
            section = perturbed.get(name)
            if section == "random":
                raise ConfigError(f"{where}: key 'params.{name}': also drawn by the perturbations' 'random'; "
                                  "a tuned parameter cannot be perturbed too")
            if section is not None:
                raise ConfigError(f"{where}: key 'params.{name}': also set by the perturbations' "
                                  f"'{section}'; a tuned parameter cannot be perturbed too")
        self.commands = tune_cfg.perturbations.commands
        self._local = lab_sweep.EvalWorker(controller) if self.pool is None else None
        self.compile_seconds = 0.0

    def _cfg(self, seed: int, n: int, horizon: float, fixed_tuned: dict) -> lab_config.SweepConfig:
        d = dict(self.base)
        # nothing is recorded (metrics only); one frame per rollout keeps the config's checks satisfied
        d.update(name=f"{self.tune_cfg.name}_eval", seed=int(seed), duration=float(horizon), record_hz=1.0 / float(horizon))
        rnd = dict(d.get("random") or {})
        if rnd.get("axes"):
            rnd["n"] = int(n)
            d["random"] = rnd
        else:
            d.pop("random", None)
        d["fixed"] = {**(d.get("fixed") or {}), **self.start_fixed, **fixed_tuned}
        if self.commands is not None:
            d.pop("joystick", None)
        return lab_config.from_dict(d, f"{self.where} (perturbations)")

    def draws(self, seed: int, n: int, horizon: float, fixed_tuned: dict) -> tuple[lab_config.SweepConfig, list[dict]]:
        """(the evaluation's sweep config, the n perturbation draws as sample dicts)."""
        cfg = self._cfg(seed, n, horizon, fixed_tuned)
        grid_names = list(cfg.grid)
        cells = list(itertools.product(*(cfg.grid[k] for k in grid_names))) or [()]
        cases = lab_sweep.cases(cfg)
        one = cfg.model_copy(update={"grid": {}, "factors": {}})
        rand = lab_sweep.samples(one)  # the random draws (or one base sample), grid and factors left out
        out = []
        for i in range(n):
            p = dict(rand[i % len(rand)])
            cell = cells[i % len(cells)]
            p.update(zip(grid_names, cell))
            factor, change = cases[(i // len(cells)) % len(cases)]
            p.update(change)
            if factor:
                p["factor"] = factor
            if self.commands is not None:
                vx, vy = self.commands[i % len(self.commands)]
                p["command.vx"], p["command.vy"] = float(vx), float(vy)
            elif cfg.joystick is not None:
                p[lab_sweep.JOYSTICK_DRAW] = i  # every candidate's copy of draw i walks the same schedule
            out.append(p)
        return cfg, out

    @staticmethod
    def samples(draws: list[dict], candidates: dict) -> list[dict]:
        """The C x P sample dicts of one evaluation: candidate c's values on every draw, candidate-major."""
        names = list(candidates)
        C = len(next(iter(candidates.values())))
        return [{**p, **{k: float(np.asarray(candidates[k])[c]) for k in names}} for c in range(C) for p in draws]

    def __call__(self, candidates: dict, *, seed: int, n_perturbations: int, horizon: float) -> dict:
        names = list(candidates)
        C = len(next(iter(candidates.values())))
        P = int(n_perturbations)
        fixed_tuned = {k: float(np.asarray(candidates[k])[0]) for k in names}
        cfg, draws = self.draws(seed, P, horizon, fixed_tuned)
        samples = self.samples(draws, candidates)
        noise = lab_sweep.seeds(cfg)["noise"]
        size = C * P
        width = min(int(self.chunk), size) if self.chunk else size
        cfg_run = cfg.model_copy(update={"chunk_size": width})
        by_group: dict[str, list[int]] = {}
        for i, s in enumerate(samples):
            by_group.setdefault(GROUPS[s["terrain.kind"]], []).append(i)
        jobs = [(group, rids[k:k + width]) for group, rids in by_group.items() for k in range(0, len(rids), width)]
        if self.pool is not None:
            cols = self.pool.evaluate(cfg_run, jobs, samples, noise, width, controller=self.controller)
        else:
            cols = [self._local.run(cfg_run, group, rids, samples, noise, width) for group, rids in jobs]
            self.compile_seconds = self._local.compile_seconds()
        out = {k: np.zeros(size) for k in ("survived", "time_frac", "vel_rmse", "torque_rms", "cot")}
        for (_, rids), c in zip(jobs, cols):
            idx = np.asarray(rids)
            out["survived"][idx] = c["survived"]
            out["time_frac"][idx] = c["t_survived"] / float(horizon)
            out["vel_rmse"][idx] = c["vel_rmse"]
            out["torque_rms"][idx] = c["tau_rms"]
            out["cot"][idx] = c["cot"]
        res = {k: v.reshape(C, P) for k, v in out.items()}
        res["survived"] = res["survived"].astype(bool)
        return res


def run_envelope(tune_cfg, out_dir, start_params: dict, where: str = "<config>", progress: bool = True,
                 ray_address: str | None = None) -> dict | None:
    """The start against the best on the config's envelope sweep (`envelope.sweep`), after tuning:
    TUNE_DIR/envelope/{start,best} are resumable sweep runs (start_params.json is the start in
    best_params.json's format) and TUNE_DIR/envelope/compare.json their paired comparison
    (hzd_jax.lab.compare). Returns the comparison (None without `envelope`)."""
    import json
    from pathlib import Path

    from ..lab.compare import compare_runs
    from ..lab.config import with_params_file
    from .config import envelope_sweep

    sweep = envelope_sweep(tune_cfg, where)
    if sweep is None:
        return None
    out = Path(out_dir)
    env = out / "envelope"
    env.mkdir(exist_ok=True)
    best_file = out / "best_params.json"
    best = json.loads(best_file.read_text())
    start_file = env / "start_params.json"
    start = {"preset_of": best["preset_of"], "params": {**best["params"], **{k: float(v) for k, v in start_params.items()}},
             "meta": {"what": "the tuning run's start values"}}
    lab_sweep.atomic_write_json(start_file, start)
    runs = []
    for name, pfile in (("start", start_file), ("best", best_file)):
        cfg = with_params_file(sweep, pfile, f"{where}: key 'envelope.sweep'")
        lab_sweep.run_sweep(cfg, env / name, resume=True, progress=progress, ray_address=ray_address)
        runs.append(env / name)
    return compare_runs(runs, names=["start", "best"], out=env)


def lab_presets(kind: str = "walking"):
    """The tuner's preset resolver: preset name -> {sweep parameter: start value} for every walking
    controller axis (element values of the preset, the preset's whole-field scales, else 1) and every PARAMS
    default."""
    import jax.numpy as jnp

    from ..control.controller import PRESETS

    def resolve(name: str) -> dict:
        if name not in PRESETS:
            raise KeyError(name)
        from ..control.controller import Params
        from ..control.nominal import NominalModel
        from ..lab.controller import apply_overrides
        from ..model import assets

        schema = lab_config.controller_schema(kind)
        params = Params.default(NominalModel.from_mjmodel(assets.load_model("flat")), dtype=jnp.float32)
        params = apply_overrides(params, schema, PRESETS[name], f"preset {name!r}")
        out = {k: s.default for k, s in lab_config.PARAMS.items() if not s.choices}
        for axis in schema.names():
            a = schema.spec(axis)
            v = np.asarray(getattr(params, a.field))
            out[axis] = float(v if a.index is None else v[a.index])
        for f in schema.fields:  # a whole-field scale starts at the preset's own (1: none)
            out[f"controller.{f}_scale"] = float(PRESETS[name].get(f"controller.{f}_scale", 1.0))
        return out

    return resolve


__all__ = ["LabEvaluator", "lab_presets", "base_sweep", "run_envelope"]
