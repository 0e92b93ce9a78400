"""From a sweep config's `controller` section to a ControllerSpec (hzd_jax.interface).

Two controller kinds are built from configs (`controller.kind`): "stand" (the joint PD hold of
hzd_jax.control.stand, started from the standing keyframe) and "walking" (the paper's Sec. IV
controller, hzd_jax.control, started from its gait's own initial state, chosen per robot from the
first command). Any other controller is passed to `run_sweep` from Python as a ControllerSpec.

The walking controller's parameters are, in order: Params.default, the preset
(hzd_jax.control.controller.PRESETS), the parameter file (`params_file`), the fields set in the
config section; the sweep's `controller.*` axes then vary them per rollout.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..interface import ControllerSpec
from .axes import AxisError, AxisSchema
from .config import ConfigError, controller_schema


def make_stand(cfg, m) -> ControllerSpec:
    """The standing hold for nominal model m (mujoco.MjModel) from a StandControllerConfig."""
    from ..control.stand import make_stand_spec

    return make_stand_spec(m, cfg.kp, cfg.kd)


def read_params_file(path: str | Path) -> dict[str, Any]:
    """The {name: value} overrides of a parameter file (JSON {"preset_of": PRESET, "params": {name: value}, ...}):
    the preset's values (`preset_of`, default 'paper': none), then the file's; names are Params fields
    (whole values) or controller axes `controller.<field>[<element>]`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"parameter file not found: {path}")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: not a JSON parameter file: {e}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("params"), dict):
        raise ConfigError(f"{path}: key 'params': expected a mapping of parameter name -> value")
    return {**preset_overrides(doc.get("preset_of", "paper"), f"{path}: key 'preset_of'"), **doc["params"]}


def preset_overrides(name, where: str) -> dict[str, Any]:
    """The {axis: value} overrides of the controller preset `name` (hzd_jax.control.controller.PRESETS), or a
    ConfigError naming `where` (the key or option that gave the name)."""
    from ..control.controller import PRESETS

    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(f"{where}: unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return PRESETS[name]


def preset_and_file(preset, params_file, where: str) -> tuple[dict[str, Any], str]:
    """The overrides of a preset (named by `where`) with a parameter file's on top, merged into one dict so that
    each name is applied once (a `*_scale` in both the preset and the file's `preset_of` scales once, not twice),
    and the label of their errors (the file, else the preset)."""
    overrides = dict(preset_overrides(preset, where))
    if params_file:
        overrides.update(read_params_file(params_file))
        return overrides, str(params_file)
    return overrides, f"preset {preset!r}"


def apply_overrides(params, schema: AxisSchema, overrides: dict[str, Any], where: str):
    """params with overrides {Params field or controller axis: value} applied (checked against the schema);
    whole-field scales (`controller.<field>_scale`) first, then absolute values."""
    import jax.numpy as jnp

    cols = {f.name: np.array(getattr(params, f.name)) for f in dataclasses.fields(params)}
    is_scale = lambda k: k not in schema.fields and k.endswith("_scale")  # noqa: E731
    for name in sorted(overrides, key=lambda k: not is_scale(k)):  # whole-field scales before absolute values
        v = overrides[name]
        if v is None:
            continue
        try:
            if name in schema.fields:
                val = schema.check_field(name, list(v) if isinstance(v, (list, tuple)) else v, f"{where}.{name}")
                cols[name][...] = np.asarray(val, cols[name].dtype)
            else:
                a = schema.spec(name)
                val = a.check(v, f"{where}.{name}")
                if a.scale:
                    cols[a.field] = cols[a.field] * np.asarray(val, cols[a.field].dtype)
                elif a.index is None:
                    cols[a.field][...] = val
                else:
                    cols[a.field][a.index] = val
        except AxisError as e:
            raise ConfigError(str(e)) from None
    return dataclasses.replace(params, **{k: jnp.asarray(c, getattr(params, k).dtype) for k, c in cols.items()})


def walking_params(cfg, params):
    """The walking controller's Params with a WalkingControllerConfig's preset, parameter file and fields applied."""
    schema = controller_schema("walking")
    params = apply_overrides(params, schema, *preset_and_file(cfg.preset, cfg.params_file, "key 'controller.preset'"))
    fields = {k: getattr(cfg, k) for k in schema.fields}
    return apply_overrides(params, schema, fields, "controller")


def make_walking(cfg, m, dtype=None) -> ControllerSpec:
    """The Sec. IV walking controller for nominal model m from a WalkingControllerConfig: the gait
    library `cfg.library` (checked against the robot model's hash), the config's parameters, and the
    gait's own initial state per robot (nearest library gait to the robot's first command)."""
    import jax.numpy as jnp

    from ..control.lab_adapter import make_walking_spec
    from ..model import assets
    from .config import resolve_library

    path = resolve_library(cfg.library)
    spec_ = make_walking_spec(m, path, model_hash=assets.file_hash(), dtype=dtype or jnp.float32)
    return dataclasses.replace(spec_, params=walking_params(cfg, spec_.params))


#: controller kind (config `controller.kind`) -> factory(controller_config, nominal MjModel) -> ControllerSpec.
CONTROLLERS: dict[str, Callable[..., ControllerSpec]] = {"stand": make_stand, "walking": make_walking}


def make_controller(cfg, m) -> ControllerSpec:
    if cfg.kind not in CONTROLLERS:
        raise ValueError(f"controller.kind {cfg.kind!r} is not available; expected one of {sorted(CONTROLLERS)}")
    return CONTROLLERS[cfg.kind](cfg, m)


__all__ = ["make_controller", "make_stand", "make_walking", "walking_params", "apply_overrides",
           "read_params_file", "preset_overrides", "preset_and_file", "CONTROLLERS"]
