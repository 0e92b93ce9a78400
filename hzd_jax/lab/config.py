"""Sweep configuration: typed, frozen, validated objects loaded from YAML/TOML/JSON files.

A sweep varies named per-rollout parameters (`PARAMS`, e.g. ``push.force``). Every
parameter has a default; a config fixes some (`fixed`), puts some on a Cartesian
`grid`, varies some one at a time (`factors`: a robustness envelope, each value with the
others at base), and draws some at random (`random`, seeded). Every grid point is combined
with each one-at-a-time case and each of the `random.n` draws.

Bad input raises `ConfigError` (a ValueError) with one message naming the file,
the key and what was expected, e.g.

    configs/x.yaml: key 'grid.plant.mass_scale[1]': expected a number in (0, 10], got -1.0

Two controllers: the standing PD hold (`controller.kind: stand`) and the walking
controller of the paper's Sec. IV (`controller.kind: walking`: gait library path, output
PD gains, foot-placement and acceleration-regulator gains).
"""

from __future__ import annotations

import contextvars
import dataclasses
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import pydantic
from pydantic import BaseModel, ConfigDict, Field

from ..errors import ConfigError
from ..interface import FailureRule


# ------------------------------------------------------------------ parameters
@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One sweepable per-rollout parameter.

    default: value when the config does not set it.
    low, high: allowed closed range (low_open: low itself excluded).
    integer: value must be an integer.
    choices: allowed values of a categorical parameter (then low/high are unused).
    unit, doc: for reports and error messages.
    """

    default: Any
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    integer: bool = False
    choices: tuple = ()
    unit: str = "-"
    doc: str = ""

    def expected(self) -> str:
        if self.choices:
            return f"one of {list(self.choices)}"
        kind = "an integer" if self.integer else "a number"
        lo = "(" if self.low_open else "["
        return f"{kind} in {lo}{self.low:g}, {self.high:g}]"

    def check(self, value, where: str) -> Any:
        """The value if it is allowed, else ConfigError naming `where`."""
        if self.choices:
            if value not in self.choices:
                raise ConfigError(f"{where}: expected {self.expected()}, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected {self.expected()}, got {value!r}")
        if self.integer and float(value) != int(value):
            raise ConfigError(f"{where}: expected {self.expected()}, got {value!r}")
        v = float(value)
        bad_low = v <= self.low if self.low_open else v < self.low
        if not math.isfinite(v) or bad_low or v > self.high:
            raise ConfigError(f"{where}: expected {self.expected()}, got {value!r}")
        return int(value) if self.integer else v


#: Maximum control delay [control steps] (static size of the delay buffer).
MAX_DELAY = 20

#: The sweepable parameters, by name. Units: SI, angles of terrain and pushes in degrees.
PARAMS: dict[str, ParamSpec] = {
    # commanded speed (constant over the rollout; `joystick` replaces it with random schedules)
    "command.vx": ParamSpec(0.0, -3.0, 3.0, unit="m/s", doc="commanded forward speed"),
    "command.vy": ParamSpec(0.0, -3.0, 3.0, unit="m/s", doc="commanded lateral speed"),
    # controller gains, as scales of the controller's own (per-output) gains
    "gains.kp_scale": ParamSpec(1.0, 0.0, 10.0, unit="-", doc="scale of every K_p"),
    "gains.kd_scale": ParamSpec(1.0, 0.0, 10.0, unit="-", doc="scale of every K_d"),
    # terrain (geometry; 'kind' selects the scene, the rest are batched model fields)
    "terrain.kind": ParamSpec("flat", choices=("flat", "slope", "step", "rough"), doc="ground type"),
    "terrain.slope": ParamSpec(0.0, -30.0, 30.0, unit="deg", doc="(slope) incline about world y, + climbs along +x"),
    "terrain.step_height": ParamSpec(0.0, -0.3, 0.3, unit="m", doc="(step) + step-up, - step-down"),
    "terrain.step_distance": ParamSpec(0.5, 0.2, 5.0, unit="m", doc="(step) x of the step edge"),
    "terrain.amplitude": ParamSpec(0.0, 0.0, 0.15, unit="m", doc="(rough) peak-to-peak bump height"),
    "terrain.wavelength": ParamSpec(1.0, 0.2, 10.0, low_open=False, unit="m", doc="(rough) shortest bump wavelength"),
    "terrain.seed": ParamSpec(0, 0, 2**31 - 1, integer=True, doc="(rough) seed of the bump phases"),
    # pushes on the pelvis (world-horizontal force)
    "push.force": ParamSpec(0.0, 0.0, 2000.0, unit="N", doc="push force magnitude"),
    "push.direction": ParamSpec(0.0, -360.0, 360.0, unit="deg", doc="push azimuth, 0 = +x (forward), 90 = +y (left)"),
    "push.duration": ParamSpec(0.1, 0.0, 5.0, unit="s", doc="push duration"),
    "push.time": ParamSpec(1.0, 0.0, 1000.0, unit="s", doc="earliest push start"),
    "push.phase": ParamSpec(0.0, 0.0, 1.0, unit="-", doc="push starts at the first phase >= this after push.time"),
    # plant vs controller mismatch (the controller keeps the nominal model)
    "plant.mass_scale": ParamSpec(1.0, 0.0, 10.0, low_open=True, doc="body masses and inertias x this"),
    "plant.inertia_scale": ParamSpec(1.0, 0.0, 10.0, low_open=True, doc="body inertias x this (on top of mass_scale)"),
    "plant.spring_scale": ParamSpec(1.0, 0.0, 10.0, low_open=True, doc="shin and heel-spring stiffness x this"),
    "plant.friction": ParamSpec(1.0, 0.0, 5.0, low_open=True, doc="sliding friction of feet and ground"),
    "plant.motor_scale": ParamSpec(1.0, 0.0, 10.0, doc="motor strength (actuator gear) x this"),
    "plant.damping_scale": ParamSpec(1.0, 0.0, 100.0, doc="joint damping x this"),
    # sensing
    "sensing.qpos_noise": ParamSpec(0.0, 0.0, 1.0, unit="rad or m", doc="std of white noise on measured qpos"),
    "sensing.qvel_noise": ParamSpec(0.0, 0.0, 100.0, unit="rad/s or m/s", doc="std of white noise on measured qvel"),
    "sensing.delay": ParamSpec(0, 0, MAX_DELAY, integer=True, unit="control steps", doc="measurement delay (1 step = 1 ms)"),
}


def controller_schema(kind: str):
    """The AxisSchema (hzd_jax.lab.axes) of a controller kind's params: which `controller.*` axes exist."""
    from .axes import axis_schema

    if kind == "walking":
        from ..control.controller import ELEMENT_NAMES, Params

        return axis_schema(Params, ELEMENT_NAMES)
    if kind == "stand":
        from ..control.stand import StandParams
        from ..model import spec

        names = {"kp": spec.ACTUATOR_NAMES, "kd": spec.ACTUATOR_NAMES, "u_ff": spec.ACTUATOR_NAMES}
        return axis_schema(StandParams, names, {"q_ref": spec.NQ})
    if kind == "python":
        return None
    raise KeyError(kind)


def param_spec(name: str, controller_kind: str = "walking") -> ParamSpec:
    """The ParamSpec of a sweep parameter: one of PARAMS, or a controller axis `controller.<field>[<el>]`
    of the given controller kind (default None: the controller's own value). KeyError for an unknown
    name, ValueError (hzd_jax.lab.axes.AxisError) for a malformed controller axis."""
    if name in PARAMS:
        return PARAMS[name]
    if not name.startswith("controller."):
        raise KeyError(name)
    schema = controller_schema(controller_kind)
    if schema is None:  # a Python controller: its own params check names and ranges at run time
        from .axes import check_name

        check_name(name)
        return ParamSpec(None, unit="-", doc="controller parameter")
    a = schema.spec(name)
    return ParamSpec(None, a.low, a.high, unit=a.unit, doc=f"controller parameter {a.field}")


# ------------------------------------------------------------------ typed sections
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class StandControllerConfig(_Strict):
    """The standing joint PD hold of hzd_jax.control.stand (keyframe ctrl feedforward + joint PD).

    kp, kd: joint-side gains per actuated joint (hip roll, hip yaw, hip pitch, knee, foot), both legs
    [N m/rad], [N m s/rad]; None = hzd_jax.model.hold.STAND_KP / STAND_KD.
    """

    kind: Literal["stand"] = "stand"
    kp: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)],
              Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] | None = None
    kd: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)],
              Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] | None = None


#: Where a relative `controller.library` path is resolved: the repository (package) root.
REPO_ROOT = Path(__file__).resolve().parents[2]
#: The default gait library of the walking controller (relative to REPO_ROOT).
DEFAULT_LIBRARY = "gaits/cassie_library.npz"


class _WalkingBase(_Strict):
    """The walking controller of the paper's Sec. IV (hzd_jax.control.controller.WalkingController).

    library: gait library .npz (`hzd gaits build`) or a single gait .npz (then a 1 x 1 library); a
        relative path is relative to the repository / package root (not the working directory);
        `hzd sweep --library PATH` overrides it. Its sha256 is stored with every result.
    preset: named parameter set (hzd_jax.control.controller.PRESETS; 'paper': the paper's gains).
    params_file: a parameter file (JSON {"params": {name: value}}, e.g. `hzd tune`'s best_params.json)
        applied on top of the preset; a relative path is relative to the working directory.
    Every field of hzd_jax.control.controller.Params (kp, kd, fp_kp, ..., see its docstring for shapes
    and units) may be given here to override the preset for the whole sweep; unset (None) = the
    controller's own value. Sweep axes `controller.<field>[<element>]` vary them per rollout.
    """

    kind: Literal["walking"] = "walking"
    library: str = Field(DEFAULT_LIBRARY, min_length=1)
    preset: str = "paper"
    params_file: str | None = None


def _walking_config_class():
    """WalkingControllerConfig: _WalkingBase plus one optional field per Params axis field (range from its metadata)."""
    from ..control.controller import ELEMENT_NAMES, Params
    from .axes import axis_schema

    schema = axis_schema(Params, ELEMENT_NAMES)
    extra = {}
    for name, (lo, hi, _unit) in schema.fields.items():
        num = Annotated[float, Field(ge=lo, le=hi)]
        n = schema.length(name)
        typ = num if n is None else Annotated[tuple[num, ...], Field(min_length=n, max_length=n)]
        extra[name] = (typ | None, None)
    return pydantic.create_model("WalkingControllerConfig", __base__=_WalkingBase, __module__=__name__, **extra)


WalkingControllerConfig = _walking_config_class()


class PythonControllerConfig(_Strict):
    """A controller given to `run_sweep(..., controller=ControllerSpec)` from Python: its `controller.*`
    axes are checked against its own params (names, ranges) when the sweep starts."""

    kind: Literal["python"] = "python"


#: The controller union (discriminated by `kind`).
ControllerConfig = Annotated[Union[StandControllerConfig, WalkingControllerConfig, PythonControllerConfig],
                             Field(discriminator="kind")]


class FailureConfig(_Strict):
    """When a rollout counts as failed (defaults: hzd_jax.interface.FailureRule, shared by every command).

    min_height: pelvis height above the lowest foot contact point [m] below which it has fallen.
    max_tilt_deg: pelvis tilt (angle of its z axis from vertical) above which it has fallen [deg].
    joint_limit_margin: a leg joint beyond its range by more than this has hit a joint limit [rad].
    max_speed: any |qvel| above this counts as an exploding (NaN-class) rollout [rad/s or m/s].
    """

    min_height: float = Field(FailureRule.min_height, gt=0, le=1.2)
    max_tilt_deg: float = Field(FailureRule.max_tilt_deg, gt=0, le=180)
    joint_limit_margin: float = Field(FailureRule.joint_limit_margin, ge=0, le=1.0)
    max_speed: float = Field(FailureRule.max_speed, gt=0)

    def rule(self) -> FailureRule:
        return FailureRule(**self.model_dump())


class UniformDist(_Strict):
    """U(low, high)."""

    dist: Literal["uniform"]
    low: float
    high: float


class NormalDist(_Strict):
    """N(mean, std^2) truncated to the parameter's allowed range (redrawn until inside)."""

    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0)


class ChoiceDist(_Strict):
    """Uniform choice among values."""

    dist: Literal["choice"]
    values: tuple[Any, ...] = Field(min_length=1)


class IntUniformDist(_Strict):
    """Integer uniform on {low, ..., high}."""

    dist: Literal["randint"]
    low: int
    high: int


Distribution = Annotated[Union[UniformDist, NormalDist, ChoiceDist, IntUniformDist], Field(discriminator="dist")]


class RandomConfig(_Strict):
    """Seeded random sampling: n draws of each axis from its distribution."""

    n: int = Field(ge=1, le=10_000_000)
    axes: dict[str, Distribution] = Field(default_factory=dict)


class JoystickConfig(_Strict):
    """Random joystick schedules: piecewise-constant commands, a new one every hold seconds,
    vx ~ U(vx[0], vx[1]), vy ~ U(vy[0], vy[1]) (replaces command.vx / command.vy)."""

    hold: float = Field(2.0, gt=0)
    vx: tuple[float, float] = (0.0, 0.0)
    vy: tuple[float, float] = (0.0, 0.0)


#: what a SweepConfig's errors name: 'SweepConfig' when built in Python, the file when read by from_dict
_WHERE: contextvars.ContextVar[str] = contextvars.ContextVar("sweep_config_where", default="SweepConfig")


class SweepConfig(_Strict):
    """A robustness sweep.

    name: label of the run.
    seed: the one seed of every random draw (parameters, sensor noise, joystick schedules).
    duration: simulated time per rollout [s].
    chunk_size: rollouts per chunk (the unit of the result files and of resume), at most; 'auto': as
        many as fit one batched call (hzd_jax.lab.sweep.plan). A batched call is narrower when the
        device's free memory holds fewer robots; neither changes a rollout's result.
    batch_width: robots per batched call (None: the longest chunk's length; narrower where the device's
        memory holds fewer). Float rounding depends on a call's width (~1e-6 relative on a CPU), so two
        sweeps give identical tables whatever their chunk sizes when they share a batch_width.
    record_hz: rate of the stored trajectories of chosen rollouts [Hz] (divides 1000).
    controller: which controller and its static settings.
    failure: failure thresholds.
    fixed: parameter values for the whole sweep (override PARAMS defaults).
    grid: parameter -> list of values (Cartesian product).
    factors: one factor at a time: parameter -> list of values. Each value is run with every other
        factor at its base value (fixed, else the default), plus one 'nominal' case with all of them
        at base; the cases are crossed with the grid and the random draws. The table's 'factor'
        column names the parameter a rollout varies ('nominal' for the base case).
    random: seeded random axes.
    joystick: random command schedules (None: constant commands).
    """

    name: str = "sweep"
    seed: int = Field(0, ge=0)
    duration: float = Field(4.0, gt=0, le=3600)
    chunk_size: Union[int, str] = "auto"
    batch_width: int | None = Field(None, ge=1, le=1_000_000)
    record_hz: float = Field(50.0, gt=0, le=1000)
    controller: ControllerConfig = Field(default_factory=StandControllerConfig)
    failure: FailureConfig = Field(default_factory=FailureConfig)
    fixed: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, tuple[Any, ...]] = Field(default_factory=dict)
    factors: dict[str, tuple[Any, ...]] = Field(default_factory=dict)
    random: RandomConfig | None = None
    joystick: JoystickConfig | None = None

    def __init__(self, **data):
        """Constructed in Python: validated like a file (one-line ConfigError naming 'SweepConfig', or the
        file `from_dict` reads, and the key)."""
        where = _WHERE.get()
        try:
            super().__init__(**data)
        except pydantic.ValidationError as e:
            raise _config_error(e, data, where) from None
        _semantic_checks(self, where)

    @pydantic.field_validator("chunk_size", mode="before")
    @classmethod
    def _chunk_size(cls, v):
        if v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 1_000_000):
            return v
        raise ValueError("expected 'auto' or an integer in [1, 1000000]")

    def n_cases(self) -> int:
        """One-factor-at-a-time cases: the nominal one plus one per factor value (1 without factors)."""
        return 1 + sum(len(v) for v in self.factors.values())

    def n_rollouts(self) -> int:
        n = 1
        for v in self.grid.values():
            n *= len(v)
        return n * self.n_cases() * (self.random.n if self.random else 1)

    def swept_axes(self) -> list[str]:
        return list(self.grid) + list(self.factors) + (list(self.random.axes) if self.random else [])


def default_config() -> SweepConfig:
    """A sweep of one nominal standing rollout (every parameter at its default)."""
    return SweepConfig()


# ------------------------------------------------------------------ loading
def _read(path: Path) -> dict:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: could not be read: {e}") from None
    suffix = path.suffix.lower()
    try:
        if suffix in (".yaml", ".yml"):
            from ..strict_yaml import load as load_yaml

            data = load_yaml(text, str(path))  # a duplicated key is an error
        elif suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        elif suffix == ".json":
            data = json.loads(text)
        else:
            raise ConfigError(f"{path}: unknown config format {suffix!r}; expected .yaml, .yml, .toml or .json")
    except ConfigError:
        raise
    except Exception as e:  # parser errors of any of the three formats
        raise ConfigError(f"{path}: could not be parsed: {' '.join(str(e).split())}") from e
    if data is None or (isinstance(data, dict) and not data and not text.strip()):
        raise ConfigError(f"{path}: empty config file; expected a mapping of sweep settings (see configs/)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def _loc(loc: tuple) -> str:
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _semantic_checks(cfg: SweepConfig, where: str) -> None:
    """Checks pydantic cannot express: parameter names, ranges, exclusivity."""
    seen: dict[str, str] = {}
    sections = ([("fixed", cfg.fixed), ("grid", cfg.grid), ("factors", cfg.factors)]
                + ([("random.axes", cfg.random.axes)] if cfg.random else []))
    for section, entries in sections:
        for name in entries:
            key = f"{section}.{name}"
            try:
                param_spec(name, cfg.controller.kind)
            except KeyError:
                raise ConfigError(f"{where}: key '{key}': unknown parameter; expected one of {sorted(PARAMS)} "
                                  "or controller.<field>[<element>]") from None
            except ValueError as e:
                raise ConfigError(f"{where}: key '{key}': {e}") from None
            if name in seen:
                raise ConfigError(f"{where}: key '{key}': parameter also set in '{seen[name]}'; set it in one place only")
            seen[name] = key
    spec_of = lambda name: param_spec(name, cfg.controller.kind)  # noqa: E731
    for name, v in cfg.fixed.items():
        spec_of(name).check(v, f"{where}: key 'fixed.{name}'")
    for section, entries in (("grid", cfg.grid), ("factors", cfg.factors)):
        for name, vs in entries.items():
            if len(vs) == 0:
                raise ConfigError(f"{where}: key '{section}.{name}': expected a non-empty list of values")
            for i, v in enumerate(vs):
                spec_of(name).check(v, f"{where}: key '{section}.{name}[{i}]'")
    if cfg.random:
        for name, d in cfg.random.axes.items():
            spec, key = spec_of(name), f"random.axes.{name}"
            at = lambda sub: f"{where}: key '{key}{sub}'"  # noqa: E731
            if spec.choices and d.dist != "choice":
                raise ConfigError(f"{at('')}: categorical parameter; expected dist 'choice', got {d.dist!r}")
            if spec.integer and d.dist not in ("choice", "randint"):
                raise ConfigError(f"{at('')}: integer parameter; expected dist 'randint' or 'choice', got {d.dist!r}")
            if d.dist in ("uniform", "randint"):
                spec.check(d.low, at(".low"))
                spec.check(d.high, at(".high"))
                if d.high < d.low:
                    raise ConfigError(f"{at('.high')}: expected >= low ({d.low}), got {d.high}")
            elif d.dist == "normal":
                spec.check(d.mean, at(".mean"))
            else:
                for i, v in enumerate(d.values):
                    spec.check(v, at(f".values[{i}]"))
    if cfg.joystick is not None and ("command.vx" in seen or "command.vy" in seen):
        raise ConfigError(f"{where}: key 'joystick': random joystick schedules replace command.vx/vy; "
                          f"remove '{seen.get('command.vx') or seen.get('command.vy')}'")
    if cfg.joystick is not None:
        for ax in ("vx", "vy"):
            lo, hi = getattr(cfg.joystick, ax)
            for v, k in ((lo, 0), (hi, 1)):
                PARAMS[f"command.{ax}"].check(v, f"{where}: key 'joystick.{ax}[{k}]'")
            if hi < lo:
                raise ConfigError(f"{where}: key 'joystick.{ax}': expected [low, high] with high >= low, got {[lo, hi]}")
    steps = 1000.0 / cfg.record_hz
    if abs(steps - round(steps)) > 1e-9:
        raise ConfigError(f"{where}: key 'record_hz': expected a rate that divides 1000 Hz (e.g. 50, 100), got {cfg.record_hz}")
    ctrl_steps = cfg.duration * 1000.0
    if abs(ctrl_steps - round(ctrl_steps)) > 1e-6 or round(ctrl_steps) % round(steps):
        raise ConfigError(f"{where}: key 'duration': expected a multiple of 1/record_hz = {1 / cfg.record_hz:g} s, got {cfg.duration}")
    # controller-specific checks (the standing hold cannot follow a speed command)
    if cfg.controller.kind == "stand":
        for name in ("command.vx", "command.vy"):
            vals = (list(cfg.grid.get(name, ())) + list(cfg.factors.get(name, ()))
                    + ([cfg.fixed[name]] if name in cfg.fixed else []))
            if cfg.random and name in cfg.random.axes:
                raise ConfigError(f"{where}: key 'random.axes.{name}': the 'stand' controller holds still; expected no speed command")
            if any(v != 0 for v in vals):
                raise ConfigError(f"{where}: key '{seen[name]}': the 'stand' controller holds still; expected 0 m/s, got {vals}")
        if cfg.joystick is not None and any(v != 0 for v in (*cfg.joystick.vx, *cfg.joystick.vy)):
            raise ConfigError(f"{where}: key 'joystick': the 'stand' controller holds still; expected zero speed ranges")


def from_dict(data: dict, where: str = "<config>") -> SweepConfig:
    """Validate a dict into a SweepConfig; errors name `where` and the key."""
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{where}: key {bad[0]!r}: unknown key; expected one of {sorted(SweepConfig.model_fields)}")
    token = _WHERE.set(where)
    try:
        return SweepConfig(**data)
    finally:
        _WHERE.reset(token)


def _config_error(e: "pydantic.ValidationError", data: dict, where: str) -> ConfigError:
    """The one-line ConfigError of a pydantic validation error of `data`."""
    if True:
        err = e.errors()[0]
        more = f" (and {e.error_count() - 1} more problems)" if e.error_count() > 1 else ""
        where_loc = _untagged(err["loc"], data)
        loc = _loc(where_loc)
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
            parent = where_loc[:-1]
            model = _model_at(parent, data)
            if model is not None:
                msg += f"; expected one of {sorted(model.model_fields)}"
        got = err.get("input")
        got_s = "" if err["type"] == "missing" else f", got {got!r}"
        return ConfigError(f"{where}: key '{loc}': {msg}{got_s}{more}")


def _untagged(loc: tuple, data: dict) -> tuple:
    """loc without the tags pydantic inserts for discriminated unions ('controller.walking.kp' ->
    'controller.kp', 'random.axes.x.uniform.low' -> 'random.axes.x.low')."""
    out, node = [], data
    for p in loc:
        if isinstance(node, dict) and isinstance(p, str) and p not in node \
                and p in (node.get("kind", "stand" if out == ["controller"] else None), node.get("dist")):
            continue  # a tag: stay at this node
        out.append(p)
        if isinstance(node, dict):
            node = node.get(p)
        elif isinstance(node, (list, tuple)) and isinstance(p, int) and 0 <= p < len(node):
            node = node[p]
        else:
            node = None
    return tuple(out)


def _model_at(loc: tuple, data: dict):
    """The pydantic model class at a location (for listing the allowed keys)."""
    model: Any = SweepConfig
    node: Any = data
    for p in loc:
        if not isinstance(p, str) or model is None:
            return None
        f = model.model_fields.get(p)
        node = node.get(p) if isinstance(node, dict) else None
        if f is None:
            return None
        ann = f.annotation
        candidates = [a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel)]
        if p == "controller" and isinstance(node, dict):
            candidates = [c for c in _controller_classes() if c.model_fields["kind"].default == node.get("kind", "stand")] or candidates
        model = candidates[0] if candidates else None
    return model


def _controller_classes():
    return [StandControllerConfig, WalkingControllerConfig, PythonControllerConfig]


def load_config(path: str | Path) -> SweepConfig:
    """Load and validate a sweep config file (.yaml/.yml, .toml or .json)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    return from_dict(_read(path), str(path))


def resolve_library(path: str | Path) -> Path:
    """The gait library file of a `controller.library` value: absolute as given; relative to the
    repository root (REPO_ROOT), or for gaits/... the shipped gaits folder where the package is installed."""
    p = Path(path).expanduser()
    if p.is_absolute():
        return p
    cands = [REPO_ROOT / p]
    if p.parts and p.parts[0] == "gaits":
        from ..gaitlib.library import gaits_dir

        cands.append(gaits_dir().joinpath(*p.parts[1:]))
    return next((c for c in cands if c.exists()), cands[0])


def with_library(cfg: SweepConfig, path: str | Path, where: str = "--library") -> SweepConfig:
    """cfg with controller.library = path (a path given on the command line: relative to the working
    directory; stored relative to REPO_ROOT when inside it). Only for the walking controller."""
    if cfg.controller.kind != "walking":
        raise ConfigError(f"{where}: a gait library applies to controller.kind 'walking'; "
                          f"this config's controller is {cfg.controller.kind!r}")
    p = Path(path).expanduser().resolve()
    try:
        value = str(p.relative_to(REPO_ROOT))
    except ValueError:
        value = str(p)
    return cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"library": value})})


def with_params_file(cfg: SweepConfig, path: str | Path, where: str = "--params") -> SweepConfig:
    """cfg with controller.params_file = path (absolute; checked to exist). Only for the walking controller."""
    if cfg.controller.kind != "walking":
        raise ConfigError(f"{where}: a parameter file applies to controller.kind 'walking'; "
                          f"this config's controller is {cfg.controller.kind!r}")
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise ConfigError(f"{where}: parameter file not found: {p}")
    return cfg.model_copy(update={"controller": cfg.controller.model_copy(update={"params_file": str(p)})})


def resolved(cfg: SweepConfig) -> dict:
    """The config with every default filled in (what is stored next to the results). An empty
    `factors` and an unset `batch_width` are left out, so run directories written before those keys existed
    still resume."""
    out = json.loads(cfg.model_dump_json())
    for key in ("factors", "batch_width"):  # keys added later: left out when unset
        if not out.get(key):
            out.pop(key, None)
    return out
