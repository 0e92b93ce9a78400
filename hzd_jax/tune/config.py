"""Tune configuration: a typed, frozen TuneConfig loaded from YAML/TOML/JSON.

    params:        lab parameter name -> {low, high, scale: log | linear, start}
    start:         a preset name ('paper') or a parameter file (.json, the format of best_params.json)
    perturbations: `sweep: PATH` (a sweep config whose fixed / grid / random / factors describe the
                   perturbations) or inline fixed / grid / random / factors / joystick, plus `commands` [[vx, vy], ...]
    objective:     weights of the per-rollout metrics (time_frac, survived rewarded; vel_rmse, torque_rms,
                   cot penalized)
    optimizer:     optax optimizer, learning-rate schedule, ES population, horizon, sigma, seed
    validation:    held-out draws (their own seed), evaluated every N iterations
    envelope:      (optional) a one-factor-at-a-time sweep config run with the start and the best parameters

Bad input raises hzd_jax.lab.config.ConfigError with one line naming the file and the key, e.g.

    configs/tune_x.yaml: key 'params.controller.kd[pelvis_roll].low': expected a number > 0 (log scale), got -1.0

Parameter names are the lab's (e.g. `controller.kp_scale`, `controller.kp[pelvis_roll]`,
`controller.fp_kd[y]`); the lab that evaluates them checks that they exist.
"""

from __future__ import annotations

import json
import math
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import pydantic
from pydantic import BaseModel, ConfigDict, Field

from ..lab.config import REPO_ROOT, ConfigError, _loc, _read, _untagged

_Finite = Annotated[float, Field(allow_inf_nan=False)]

#: Optax optimizers a config may name: each is called as optax.NAME(learning_rate=schedule, **options).
OPTIMIZERS = ("adabelief", "adafactor", "adagrad", "adam", "adamax", "adamaxw", "adamw", "amsgrad", "lamb",
              "lion", "nadam", "nadamw", "novograd", "radam", "rmsprop", "sgd", "yogi")

#: Per-rollout metrics of `evaluate` and the sign of their weight in the fitness (+ rewarded, - penalized).
METRIC_SIGN = {"time_frac": +1.0, "survived": +1.0, "vel_rmse": -1.0, "torque_rms": -1.0, "cot": -1.0}

#: The built-in presets' values where no lab presets are passed: the paper's gains are scale 1.
BUILTIN_PRESETS = {"paper": {}}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class ParamConfig(_Strict):
    """One tuned parameter.

    low, high: bounds of its natural value (low < high; low > 0 for scale 'log').
    scale: 'log' (the sigmoid maps onto [log low, log high]: for gains, ratios matter) or 'linear'.
    start: its start value (strictly inside (low, high)); None = from `start`.
    """

    low: _Finite
    high: _Finite
    scale: Literal["log", "linear"]
    start: _Finite | None = None


class PerturbationsConfig(_Strict):
    """The perturbation distribution of training and validation draws (interpreted by the lab).

    sweep: path of a sweep config whose fixed / grid / random / factors (and controller, failure) are used;
        relative: to the working directory, else to the repository root. Excludes the inline sections.
    fixed, grid, random, factors: as in a sweep config (kept as plain mappings for the lab).
    commands: commanded speeds [[vx, vy], ...] [m/s]; None = the sweep's own.
    joystick: random command schedules as in a sweep config ({hold, vx, vy}: a new command every hold seconds),
        instead of constant commands; each draw's schedule is the same for every candidate.
    """

    sweep: str | None = None
    fixed: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, Any] = Field(default_factory=dict)
    random: dict[str, Any] | None = None
    factors: dict[str, Any] = Field(default_factory=dict)
    commands: tuple[tuple[_Finite, _Finite], ...] | None = Field(None, min_length=1)
    joystick: dict[str, Any] | None = None


class ObjectiveConfig(_Strict):
    """Weights (>= 0) of the per-rollout metrics; fitness = sum(sign * weight * metric), averaged over draws.

    time_frac: time survived / horizon (the smooth survival) [-], rewarded.
    survived: 1 if the rollout did not fail [-], rewarded.
    vel_rmse: velocity tracking error [m/s], penalized.
    torque_rms: RMS motor torque [N m], penalized.
    cot: cost of transport [-], penalized.
    """

    time_frac: float = Field(1.0, ge=0, allow_inf_nan=False)
    survived: float = Field(0.0, ge=0, allow_inf_nan=False)
    vel_rmse: float = Field(0.0, ge=0, allow_inf_nan=False)
    torque_rms: float = Field(0.0, ge=0, allow_inf_nan=False)
    cot: float = Field(0.0, ge=0, allow_inf_nan=False)


class ConstantSchedule(_Strict):
    """learning rate = optimizer.learning_rate."""

    kind: Literal["constant"] = "constant"


class CosineSchedule(_Strict):
    """Cosine decay from learning_rate to alpha * learning_rate over optimizer.iterations."""

    kind: Literal["cosine"]
    alpha: float = Field(0.0, ge=0, le=1)


class ExponentialSchedule(_Strict):
    """learning_rate * decay_rate ** (iteration / transition_steps) (floored exponent with staircase)."""

    kind: Literal["exponential"]
    decay_rate: float = Field(gt=0, le=1)
    transition_steps: int = Field(1, ge=1)
    staircase: bool = False


Schedule = Annotated[Union[ConstantSchedule, CosineSchedule, ExponentialSchedule], Field(discriminator="kind")]


class OptimizerConfig(_Strict):
    """The optimizer and the evolution-strategies population.

    name: optax optimizer (one of OPTIMIZERS); options: its further keyword arguments (e.g. b1, momentum).
    learning_rate: peak step size in the scaled space z; schedule: its schedule.
    pairs: antithetic pairs per iteration (2 * pairs perturbed candidates, plus the mean for the log).
    perturbations: perturbation draws per candidate per iteration (shared by all candidates).
    iterations: ES iterations. horizon: simulated time per rollout [s].
    sigma: std of the ES perturbations in z. seed: seed of the ES noise and the training draws.
    chunk_size: rollouts per batched engine call (None: an iteration's candidates x draws in one call per
        scene group); a device-memory knob, and the unit of work of `hzd tune --ray-address`.
    """

    name: str = "adam"
    learning_rate: float = Field(0.1, gt=0, allow_inf_nan=False)
    options: dict[str, Any] = Field(default_factory=dict)
    schedule: Schedule = Field(default_factory=ConstantSchedule)
    pairs: int = Field(8, ge=1, le=1_000_000)
    perturbations: int = Field(8, ge=1, le=1_000_000)
    iterations: int = Field(20, ge=1, le=1_000_000)
    horizon: float = Field(5.0, gt=0, le=3600)
    sigma: float = Field(0.3, gt=0, le=10)
    seed: int = Field(0, ge=0, lt=2**32)
    chunk_size: int | None = Field(None, ge=1, le=10_000_000)


class ValidationConfig(_Strict):
    """Held-out perturbation draws evaluating the current mean.

    n: draws. seed: their seed (passed to evaluate as is; must differ from optimizer.seed).
    every: evaluate at iterations 0, every, 2 every, ... and after the last one.
    horizon: simulated time per rollout [s]; None = optimizer.horizon.
    """

    n: int = Field(32, ge=1, le=10_000_000)
    seed: int = Field(1000, ge=0, lt=2**32)
    every: int = Field(5, ge=1)
    horizon: float | None = Field(None, gt=0, le=3600)


class EnvelopeConfig(_Strict):
    """The start against the best on a one-factor-at-a-time envelope, swept after the last iteration.

    sweep: path of a sweep config with `factors` (e.g. configs/walk_envelope_cpu.yaml); relative: to the
        working directory, else to the repository root.
    """

    sweep: str = Field(min_length=1)


class TuneConfig(_Strict):
    """A tuning run (see the module docstring)."""

    name: str = "tune"
    params: dict[str, ParamConfig] = Field(min_length=1)
    start: str = Field("paper", min_length=1)
    perturbations: PerturbationsConfig = Field(default_factory=PerturbationsConfig)
    objective: ObjectiveConfig = Field(default_factory=ObjectiveConfig)
    optimizer: OptimizerConfig = Field(default_factory=OptimizerConfig)
    validation: ValidationConfig = Field(default_factory=ValidationConfig)
    envelope: EnvelopeConfig | None = None

    @property
    def start_is_file(self) -> bool:
        """`start` names a parameter file (ends in .json) rather than a preset."""
        return self.start.lower().endswith(".json")

    @property
    def validation_horizon(self) -> float:
        return self.validation.horizon if self.validation.horizon is not None else self.optimizer.horizon


# ------------------------------------------------------------------ files next to the config
def resolve_path(path: str) -> Path | None:
    """A path named in a config: absolute as given; relative: the working directory, else the repository
    root. None if it exists in neither."""
    p = Path(path).expanduser()
    cands = [p] if p.is_absolute() else [p, REPO_ROOT / p]
    return next((c for c in cands if c.exists()), None)


class ParamFile(_Strict):
    """A parameter file (best_params.json; accepted by `start:`).

    preset_of: the preset the values are relative to (every parameter not listed keeps its value).
    params: parameter name -> natural value. meta: provenance (free-form).
    """

    preset_of: str = Field("paper", min_length=1)
    params: dict[str, _Finite]
    meta: dict[str, Any] = Field(default_factory=dict)


def load_param_file(path: str | Path, where: str | None = None) -> ParamFile:
    """Read and validate a parameter file; errors name `where` (default: the file)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{where or path}: parameter file not found: {path}")
    return _validate(ParamFile, _read_in(path, where), where or str(path))


def _read_in(path: Path, where: str | None) -> dict:
    """_read, its errors prefixed with `where` (the config and key naming the file)."""
    try:
        return _read(path)
    except ConfigError as e:
        if where is None:
            raise
        raise ConfigError(f"{where}: {e}") from None


def sweep_content(cfg: TuneConfig, where: str = "<config>") -> dict | None:
    """The raw mapping of the sweep config named by perturbations.sweep (None without one)."""
    if cfg.perturbations.sweep is None:
        return None
    p = resolve_path(cfg.perturbations.sweep)
    if p is None:
        raise ConfigError(f"{where}: key 'perturbations.sweep': file not found: {cfg.perturbations.sweep} "
                          f"(relative to the working directory or {REPO_ROOT})")
    return _read_in(p, f"{where}: key 'perturbations.sweep'")


def start_file(cfg: TuneConfig, where: str = "<config>") -> ParamFile | None:
    """The parameter file named by `start` (None for a preset)."""
    if not cfg.start_is_file:
        return None
    p = resolve_path(cfg.start)
    if p is None:
        raise ConfigError(f"{where}: key 'start': parameter file not found: {cfg.start} "
                          f"(relative to the working directory or {REPO_ROOT})")
    return load_param_file(p, f"{where}: key 'start' ({p})")


# ------------------------------------------------------------------ validation
def _as_model(ann, node):
    """The pydantic model class an annotation stands for at a data node (unions: by 'kind'); else None."""
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    if typing.get_origin(ann) is typing.Annotated:
        return _as_model(typing.get_args(ann)[0], node)
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        cands = [m for m in (_as_model(a, node) for a in typing.get_args(ann)) if m is not None]
        if isinstance(node, dict) and "kind" in node:
            cands = [c for c in cands if "kind" in c.model_fields
                     and node["kind"] in typing.get_args(c.model_fields["kind"].annotation)] or cands
        return cands[0] if cands else None
    return None


def _model_at(root: type[BaseModel], loc: tuple, data: Any):
    """The pydantic model class at a location of the data (for listing the allowed keys); None if none."""
    ann, node = root, data
    for p in loc:
        model = _as_model(ann, node)
        if model is not None:
            if p not in model.model_fields:
                return None
            ann = model.model_fields[p].annotation
        elif typing.get_origin(ann) is dict:
            ann = typing.get_args(ann)[1]
        else:
            return None
        node = node.get(p) if isinstance(node, dict) else None
    return _as_model(ann, node)


def _validate(model: type[BaseModel], data: dict, where: str):
    try:
        return model.model_validate(data)
    except pydantic.ValidationError as e:
        err = e.errors()[0]
        more = f" (and {e.error_count() - 1} more problems)" if e.error_count() > 1 else ""
        loc_t = _untagged(err["loc"], data)
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
            parent = _model_at(model, loc_t[:-1], data)
            if parent is not None:
                msg += f"; expected one of {sorted(parent.model_fields)}"
        got = "" if err["type"] == "missing" else f", got {err.get('input')!r}"
        raise ConfigError(f"{where}: key '{_loc(loc_t)}': {msg}{got}{more}") from None


def _semantic_checks(cfg: TuneConfig, where: str) -> None:
    """What pydantic cannot express: bounds, optimizer names, exclusive sections, seeds."""
    at = lambda key: f"{where}: key '{key}'"  # noqa: E731
    for name, p in cfg.params.items():
        if not name.strip() or any(c.isspace() for c in name):
            raise ConfigError(f"{at('params')}: expected parameter names without spaces, got {name!r}")
        key = f"params.{name}"
        if p.scale == "log" and p.low <= 0:
            raise ConfigError(f"{at(key + '.low')}: expected a number > 0 (log scale), got {p.low!r}")
        if not p.high > p.low:
            raise ConfigError(f"{at(key + '.high')}: expected a number > low ({p.low!r}), got {p.high!r}")
        if p.start is not None and not p.low < p.start < p.high:
            raise ConfigError(f"{at(key + '.start')}: expected a number strictly inside ({p.low!r}, {p.high!r}), "
                              f"got {p.start!r}")
    pert = cfg.perturbations
    if pert.sweep is not None:
        inline = ([k for k in ("fixed", "grid", "factors") if getattr(pert, k)] + (["random"] if pert.random else [])
                  + (["joystick"] if pert.joystick else []))
        if inline:
            raise ConfigError(f"{at('perturbations.' + inline[0])}: 'perturbations.sweep' already names the "
                              f"perturbations; give either sweep or inline fixed/grid/random/factors/joystick")
    if pert.commands is not None and pert.joystick:
        raise ConfigError(f"{at('perturbations.joystick')}: 'perturbations.commands' already sets constant commands; "
                          "give either commands or joystick")
    if not any(getattr(cfg.objective, k) > 0 for k in METRIC_SIGN):
        raise ConfigError(f"{at('objective')}: expected at least one weight > 0 among {list(METRIC_SIGN)}")
    opt = cfg.optimizer
    if opt.name not in OPTIMIZERS:
        raise ConfigError(f"{at('optimizer.name')}: expected one of {list(OPTIMIZERS)}, got {opt.name!r}")
    try:
        build_optimizer(cfg)
    except TypeError as e:
        raise ConfigError(f"{at('optimizer.options')}: optax.{opt.name} does not accept these options "
                          f"{dict(opt.options)}: {' '.join(str(e).split())}") from None
    if cfg.validation.seed == opt.seed:
        raise ConfigError(f"{at('validation.seed')}: expected a seed other than optimizer.seed "
                          f"({opt.seed}): validation draws must be held out from training, got {cfg.validation.seed}")


def schedule_of(cfg: TuneConfig):
    """The optax learning-rate schedule of cfg.optimizer (iteration -> learning rate)."""
    import optax

    o, s = cfg.optimizer, cfg.optimizer.schedule
    if s.kind == "constant":
        return optax.constant_schedule(o.learning_rate)
    if s.kind == "cosine":
        return optax.cosine_decay_schedule(o.learning_rate, decay_steps=o.iterations, alpha=s.alpha)
    return optax.exponential_decay(o.learning_rate, transition_steps=s.transition_steps,
                                   decay_rate=s.decay_rate, staircase=s.staircase)


def build_optimizer(cfg: TuneConfig):
    """The optax GradientTransformation of cfg.optimizer: optax.NAME(learning_rate=schedule, **options)."""
    import optax

    return getattr(optax, cfg.optimizer.name)(learning_rate=schedule_of(cfg), **cfg.optimizer.options)


def from_dict(data: dict, where: str = "<config>") -> TuneConfig:
    """Validate a mapping into a TuneConfig (also reads the sweep and start files it names)."""
    cfg = _validate(TuneConfig, data, where)
    _semantic_checks(cfg, where)
    sweep = sweep_content(cfg, where)
    if sweep is not None and cfg.perturbations.commands is None and not sweep:
        raise ConfigError(f"{where}: key 'perturbations.sweep': the sweep config {cfg.perturbations.sweep} is empty")
    start_file(cfg, where)
    envelope_sweep(cfg, where)
    return cfg


def envelope_sweep(cfg: TuneConfig, where: str = "<config>"):
    """The envelope's sweep config (a lab SweepConfig with `factors`), None without `envelope`."""
    if cfg.envelope is None:
        return None
    from ..lab.config import load_config as load_sweep

    p = resolve_path(cfg.envelope.sweep)
    if p is None:
        raise ConfigError(f"{where}: key 'envelope.sweep': file not found: {cfg.envelope.sweep} "
                          f"(relative to the working directory or {REPO_ROOT})")
    try:
        sweep = load_sweep(p)
    except ConfigError as e:
        raise ConfigError(f"{where}: key 'envelope.sweep': {e}") from None
    if not sweep.factors:
        raise ConfigError(f"{where}: key 'envelope.sweep': expected a sweep config with a 'factors' section "
                          f"(one factor at a time), got {p} without one")
    if sweep.controller.kind != "walking":
        raise ConfigError(f"{where}: key 'envelope.sweep': expected controller.kind 'walking' (the tuned "
                          f"parameters are the walking controller's), got {sweep.controller.kind!r} in {p}")
    return sweep


def load_config(path: str | Path) -> TuneConfig:
    """Load and validate a tune config file (.yaml/.yml, .toml or .json)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    return from_dict(_read(path), str(path))


def resolved(cfg: TuneConfig, start_values: dict[str, float], where: str = "<config>") -> dict:
    """What is stored as TUNE_DIR/config.yaml and compared on resume: the config with every default
    filled in, the start values of every parameter, and the contents of the sweep and start files."""
    out = json.loads(cfg.model_dump_json())
    out["resolved"] = {
        "start_values": {k: float(v) for k, v in start_values.items()},
        "sweep_config": sweep_content(cfg, where),
        "start_file": None if not cfg.start_is_file else json.loads(start_file(cfg, where).model_dump_json()),
    }
    return out


def start_values(cfg: TuneConfig, presets=None, where: str = "<config>") -> tuple[dict[str, float], str, dict]:
    """(start value of every tuned parameter, base preset name, every value of the start file).

    Precedence: params.NAME.start, then the start file's params, then the preset. `presets`: the lab's
    preset resolver, preset name -> {parameter name: value} (a mapping or a callable; KeyError = unknown
    preset); without it only BUILTIN_PRESETS are known, where a parameter ending in '_scale' starts at 1.
    """
    pf = start_file(cfg, where)
    base = pf.preset_of if pf is not None else cfg.start
    file_params = dict(pf.params) if pf is not None else {}
    key = "start" if pf is None else "start (preset_of)"
    try:
        if presets is None:
            preset = dict(BUILTIN_PRESETS[base])
        elif callable(presets):
            preset = dict(presets(base))
        else:
            preset = dict(presets[base])
    except KeyError:
        known = sorted(BUILTIN_PRESETS) if presets is None or callable(presets) else sorted(presets)
        raise ConfigError(f"{where}: key '{key}': unknown preset {base!r}; expected one of {known} "
                          f"or a parameter file (.json)") from None
    out = {}
    for name, p in cfg.params.items():
        if p.start is not None:
            v, src = p.start, f"params.{name}.start"
        elif name in file_params:
            v, src = file_params[name], f"start ({cfg.start})"
        elif name in preset:
            v, src = preset[name], f"start (preset {base!r})"
        elif presets is None and name.endswith("_scale"):
            v, src = 1.0, f"start (preset {base!r})"
        else:
            raise ConfigError(f"{where}: key 'params.{name}.start': preset {base!r} gives no value for "
                              f"{name!r}; set params.{name}.start")
        v = float(v)
        if not (math.isfinite(v) and p.low < v < p.high):
            raise ConfigError(f"{where}: key '{src}': start value of {name!r} must lie strictly inside "
                              f"({p.low!r}, {p.high!r}), got {v!r}")
        out[name] = v
    return out, base, file_params
