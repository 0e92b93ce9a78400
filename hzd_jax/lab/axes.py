"""Controller parameters as sweep axes: `controller.<field>` and `controller.<field>[<element>]`.

Every array field of a controller's params dataclass is an axis. A scalar field is
`controller.<field>`; an element of a vector field is `controller.<field>[<name>]` (names from the
controller's element names, e.g. `controller.kp[pelvis_roll]`, `controller.fp_kd[y]`) or
`controller.<field>[<index>]`; `controller.<field>_scale` scales the whole field (e.g.
`controller.kd_scale`: every K_d), applied before the element axes (which set absolute values) and
before the sweep's `gains.kp_scale` / `gains.kd_scale`, which perturb whatever the controller uses. The allowed range and unit of a field come from its dataclass
field metadata (`{"range": (low, high), "unit": ...}`); fields marked `{"axis": False}` are not
axes. The default of an axis is the controller's own nominal value: the params dataclass is the
one source of defaults.

    schema = axis_schema(Params, ELEMENT_NAMES)          # static: for validating configs
    p = schema.spec("controller.kp[pelvis_roll]")         # -> AxisSpec(field, index, low, high, unit)
    batched = apply_axes(nominal_params, schema, samples)  # (n, ...) params for n rollouts
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np

PREFIX = "controller."
_NAME = re.compile(r"^controller\.([A-Za-z_][A-Za-z0-9_]*)(?:\[([A-Za-z0-9_]+)\])?$")


class AxisError(ValueError):
    """An unknown or malformed controller axis name, or a value outside its range."""


def check_name(name: str) -> tuple[str, str | None]:
    """(field, element or None) of a well-formed axis name, else AxisError."""
    m = _NAME.match(name)
    if not m:
        raise AxisError(f"'{name}': expected controller.<field> or controller.<field>[<element>]")
    return m.group(1), m.group(2)


#: Allowed range of a `controller.<field>_scale` axis [-].
SCALE_RANGE = (0.0, 100.0)


@dataclasses.dataclass(frozen=True)
class AxisSpec:
    """One controller axis: params field, element index (None for a scalar field or a whole-field scale),
    allowed closed range, unit; scale: the axis multiplies the whole field."""

    name: str
    field: str
    index: int | None
    low: float
    high: float
    unit: str
    scale: bool = False

    def expected(self) -> str:
        return f"a number in [{self.low:g}, {self.high:g}]"

    def check(self, value, where: str) -> float:
        """The value as a float if it is a finite number in range, else AxisError naming `where`."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)) \
                or not self.low <= float(value) <= self.high:
            raise AxisError(f"{where}: expected {self.expected()} [{self.unit}], got {value!r}")
        return float(value)


@dataclasses.dataclass(frozen=True)
class AxisSchema:
    """The axes of one params dataclass.

    fields: field -> (low, high, unit) of every axis field; element_names: field -> element names
    (vector fields; a field not listed is a scalar unless `lengths` gives its length);
    lengths: field -> length of vector fields without element names (indices only)."""

    fields: dict[str, tuple[float, float, str]]
    element_names: dict[str, tuple[str, ...]]
    lengths: dict[str, int] = dataclasses.field(default_factory=dict)

    def length(self, field: str) -> int | None:
        if field in self.element_names:
            return len(self.element_names[field])
        return self.lengths.get(field)

    def names(self) -> list[str]:
        """Every axis name (elements by name where the field has element names)."""
        out = []
        for f in self.fields:
            n = self.length(f)
            if n is None:
                out.append(PREFIX + f)
            else:
                names = self.element_names.get(f) or tuple(str(i) for i in range(n))
                out += [f"{PREFIX}{f}[{e}]" for e in names]
        return out

    def spec(self, name: str) -> AxisSpec:
        """The AxisSpec of an axis name, else AxisError saying what is expected."""
        field, elem = check_name(name)
        if field not in self.fields and field.endswith("_scale") and field[:-6] in self.fields and elem is None:
            return AxisSpec(name, field[:-6], None, *SCALE_RANGE, "-", scale=True)
        if field not in self.fields:
            raise AxisError(f"'{name}': the controller has no parameter {field!r}; expected one of {sorted(self.fields)}")
        lo, hi, unit = self.fields[field]
        n = self.length(field)
        if n is None:
            if elem is not None:
                raise AxisError(f"'{name}': {field!r} is a scalar; expected controller.{field} without [..]")
            return AxisSpec(name, field, None, lo, hi, unit)
        if elem is None:
            names = self.element_names.get(field) or tuple(range(n))
            raise AxisError(f"'{name}': {field!r} has {n} elements; expected controller.{field}[<element>] "
                            f"with one of {list(names)}")
        names = self.element_names.get(field, ())
        if elem in names:
            idx = names.index(elem)
        elif elem.isdigit() and int(elem) < n:
            idx = int(elem)
        else:
            raise AxisError(f"'{name}': unknown element {elem!r} of {field!r}; expected one of "
                            f"{list(names) if names else list(range(n))} or an index below {n}")
        return AxisSpec(name, field, idx, lo, hi, unit)

    def check_field(self, field: str, value, where: str):
        """A whole-field value (a number, or a list of the field's length) checked against the range."""
        lo, hi, unit = self.fields[field]
        n = self.length(field)
        vals = [value] if n is None else value
        if n is not None and (not isinstance(value, (list, tuple)) or len(value) != n):
            raise AxisError(f"{where}: expected a list of {n} numbers in [{lo:g}, {hi:g}] [{unit}], got {value!r}")
        spec = AxisSpec(field, field, None, lo, hi, unit)
        out = [spec.check(v, where if n is None else f"{where}[{i}]") for i, v in enumerate(vals)]
        return out[0] if n is None else tuple(out)


def axis_schema(params_cls, element_names: dict[str, tuple[str, ...]] | None = None,
                lengths: dict[str, int] | None = None) -> AxisSchema:
    """The AxisSchema of a params dataclass from its fields' metadata (range default (-inf, inf), unit '-')."""
    fields = {}
    for f in dataclasses.fields(params_cls):
        if f.metadata.get("axis", True) is False:
            continue
        lo, hi = f.metadata.get("range", (-math.inf, math.inf))
        fields[f.name] = (float(lo), float(hi), str(f.metadata.get("unit", "-")))
    return AxisSchema(fields, dict(element_names or {}), dict(lengths or {}))


def schema_of_params(params, element_names: dict[str, tuple[str, ...]] | None = None) -> AxisSchema:
    """The AxisSchema of a params *value* (lengths taken from its arrays): for controllers given in Python."""
    base = axis_schema(type(params), element_names)
    lengths = {}
    for f in base.fields:
        shape = np.shape(getattr(params, f))
        if len(shape) > 1:
            raise AxisError(f"controller parameter {f!r} has shape {shape}; only scalars and vectors are axes")
        if len(shape) == 1 and f not in base.element_names:
            lengths[f] = shape[0]
    return dataclasses.replace(base, lengths=lengths)


def apply_axes(params, schema: AxisSchema, values: dict[str, np.ndarray], n: int, scales: dict[str, np.ndarray] | None = None):
    """(n, ...) batched params: the nominal `params` for every rollout, with each axis of `values`
    (axis name -> (n,) values) set, then each field of `scales` (field -> (n,) factor) multiplied."""
    import jax.numpy as jnp

    cols = {}
    for f in dataclasses.fields(params):
        a = np.asarray(getattr(params, f.name))
        cols[f.name] = np.repeat(a[None], n, axis=0)  # in the params' own dtype (float32 on the fast path)
    specs = {name: schema.spec(name) for name in values}
    for name in sorted(values, key=lambda k: not specs[k].scale):  # whole-field scales first
        s, v = specs[name], values[name]
        v = np.asarray(v, np.float64).astype(cols[s.field].dtype)
        if s.scale:
            cols[s.field] = cols[s.field] * v.reshape((n,) + (1,) * (cols[s.field].ndim - 1))
        elif s.index is None:
            cols[s.field][:] = v.reshape((n,) + (1,) * (cols[s.field].ndim - 1))
        else:
            cols[s.field][:, s.index] = v
    for field, k in (scales or {}).items():
        if field in cols:
            c = cols[field]
            cols[field] = c * np.asarray(k, np.float64).astype(c.dtype).reshape((n,) + (1,) * (c.ndim - 1))
    out: dict[str, Any] = {}
    for f in dataclasses.fields(params):
        ref = getattr(params, f.name)
        out[f.name] = jnp.asarray(cols[f.name], dtype=getattr(ref, "dtype", None))
    return dataclasses.replace(params, **out)


__all__ = ["AxisError", "AxisSpec", "AxisSchema", "axis_schema", "schema_of_params", "apply_axes", "check_name", "PREFIX"]
