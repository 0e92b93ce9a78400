"""Configuration of a gait-library build: a typed, frozen object with defaults, loaded
from a YAML file and validated (errors name the file, the key and what was expected).

    grid:
      vx: [-0.6, 1.2, 0.1]      # [min, max, step] forward speed [m/s]
      vy: [-0.4, 0.4, 0.1]      # [min, max, step] lateral speed [m/s]
    solver: hzd_jax.gait.optimize:solve_gait   # the project's optimizer; any other "module:function"
                                               # is imported by name inside each worker (a test double)
    solver_options: {}          # passed to the solver as `options`
    mirror: false               # true: solve vy >= 0, mirror it to vy < 0, then solve what is left
    polish: null                # {tol, max_rounds, tries} (any subset, {} = defaults): re-solve outliers
    out: ../gaits/cassie_library.npz   # library file; relative paths are relative to the config file
    build_dir: null             # per-gait files; default <out>.build
    workers: null               # parallel solver processes; default os.cpu_count(); 0 = in this process
    max_attempts: 3             # attempts per gait (warm starts from different neighbours, then cold)
    ray_address: null           # Ray cluster address (ray.init(address=...)); null = local processes

The grid axes are min + step * k, k = 0 .. round((max - min) / step), rounded to 1e-9.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

#: the name of the project's optimizer (hzd_jax.gait.optimize.solve_gait) in configs, build.json and library files
DEFAULT_SOLVER = "hzd_jax.gait.optimize:solve_gait"
#: the shipped library (the same file as hzd_jax.gaitlib.library.default_library_path() in a source tree)
DEFAULT_OUT = Path(__file__).resolve().parents[2] / "gaits" / "cassie_library.npz"


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """One speed axis: min, max, step [m/s] (min <= max, step > 0, (max - min)/step integral)."""

    min: float
    max: float
    step: float

    def values(self) -> np.ndarray:
        """(n,) grid values [m/s]."""
        n = int(round((self.max - self.min) / self.step)) + 1
        return np.round(self.min + self.step * np.arange(n), 9)


@dataclasses.dataclass(frozen=True)
class PolishConfig:
    """The polish stage (hzd_jax.gaitbuild.polish): a gait whose objective exceeds its neighbours'
    prediction by more than `tol` (relative) is re-solved from up to `tries` neighbours per round,
    for at most `max_rounds` rounds. A gait whose coefficients deviate from its neighbours'
    interpolation by more than `smooth` typical neighbour steps (hzd_jax.gaitlib.smoothness) is
    re-solved too, warm-started from the other side (0, the default: off; 2.0 flags the shipped library's 10 vx >= 1.1 edge gaits)."""

    tol: float = 0.02
    max_rounds: int = 4
    tries: int = 2
    smooth: float = 0.0


@dataclasses.dataclass(frozen=True)
class BuildConfig:
    """A library build.

    vx, vy: the grid axes [m/s] (default: the paper's 19 x 9 grid, 171 gaits)
    solver: dotted path "module:function" of solve_gait(vx, vy, warm_start, options) -> GaitRecord
    solver_options: options dict passed to every solve (JSON-able)
    mirror: solve the vy >= 0 half first, write its mirror images at -vy (hzd_jax.gaitbuild.mirror),
        then solve the grid points still unsolved (those whose mirror source failed)
    polish: the polish stage run after the solves (None: no polish)
    out: library file path; build_dir: folder of per-gait files and status (default <out>.build)
    workers: number of solver processes (None: os.cpu_count(); 0: solve in this process, serially)
    max_attempts: attempts per gait before it is recorded as failed
    ray_address: Ray cluster address, or None for local processes
    source: the file this config was read from (None for defaults)
    """

    vx: GridAxis = GridAxis(-0.6, 1.2, 0.1)
    vy: GridAxis = GridAxis(-0.4, 0.4, 0.1)
    solver: str = DEFAULT_SOLVER
    solver_options: dict = dataclasses.field(default_factory=dict)
    mirror: bool = False
    polish: PolishConfig | None = None
    out: Path = DEFAULT_OUT
    build_dir: Path | None = None
    workers: int | None = None
    max_attempts: int = 3
    ray_address: str | None = None
    source: Path | None = None

    @property
    def vx_axis(self) -> np.ndarray:
        return self.vx.values()

    @property
    def vy_axis(self) -> np.ndarray:
        return self.vy.values()

    @property
    def resolved_build_dir(self) -> Path:
        return Path(self.build_dir) if self.build_dir is not None else Path(str(self.out) + ".build")

    @property
    def resolved_workers(self) -> int:
        return (os.cpu_count() or 1) if self.workers is None else self.workers

    def replace(self, **kw) -> "BuildConfig":
        return dataclasses.replace(self, **kw)

    def to_dict(self) -> dict:
        """JSON-able form (written next to the build's results)."""
        return {
            "grid": {"vx": [self.vx.min, self.vx.max, self.vx.step], "vy": [self.vy.min, self.vy.max, self.vy.step]},
            "solver": self.solver,
            "solver_options": dict(self.solver_options),
            "mirror": self.mirror,
            "polish": dataclasses.asdict(self.polish) if self.polish is not None else None,
            "out": str(self.out),
            "build_dir": str(self.resolved_build_dir),
            "workers": self.workers,
            "max_attempts": self.max_attempts,
            "ray_address": self.ray_address,
            "source": str(self.source) if self.source else None,
        }


_KEYS = {"grid", "solver", "solver_options", "mirror", "polish", "out", "build_dir", "workers", "max_attempts", "ray_address"}


def _err(where, key, expected, got) -> ValueError:
    return ValueError(f"{where}: key {key!r}: expected {expected}, got {got!r}")


def _axis(where: str, key: str, v) -> GridAxis:
    exp = "[min, max, step] of numbers with min <= max, step > 0 and (max - min)/step an integer"
    if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise _err(where, key, exp, v)
    lo, hi, step = (float(x) for x in v)
    if not (step > 0 and lo <= hi and np.isfinite([lo, hi, step]).all()):
        raise _err(where, key, exp, v)
    k = (hi - lo) / step
    if abs(k - round(k)) > 1e-6:
        raise _err(where, key, exp, v)
    return GridAxis(lo, hi, step)


def _dotted(where: str, key: str, v) -> str:
    if not isinstance(v, str) or v.count(":") != 1 or not all(v.split(":")):
        raise _err(where, key, 'a dotted path "package.module:function"', v)
    return v


def polish_config(p, where: str = "config", key: str = "polish", **override) -> PolishConfig:
    """Validate a polish mapping {tol, max_rounds, tries, smooth} (missing keys: defaults; `override` entries
    that are not None replace the mapping's)."""
    if not isinstance(p, dict) or set(p) - {"tol", "max_rounds", "tries", "smooth"}:
        raise _err(where, key, "null or a mapping with keys tol, max_rounds, tries, smooth", p)
    p = {**p, **{k: v for k, v in override.items() if v is not None}}
    tol = p.get("tol", PolishConfig.tol)
    if not isinstance(tol, (int, float)) or isinstance(tol, bool) or not (np.isfinite(tol) and tol > 0):
        raise _err(where, f"{key}.tol", "a positive relative objective excess", tol)
    for k in ("max_rounds", "tries"):
        v = p.get(k, getattr(PolishConfig, k))
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise _err(where, f"{key}.{k}", "an integer >= 1", v)
    smooth = p.get("smooth", PolishConfig.smooth)
    if not isinstance(smooth, (int, float)) or isinstance(smooth, bool) or not (np.isfinite(smooth) and smooth >= 0):
        raise _err(where, f"{key}.smooth", "a deviation threshold >= 0 in neighbour steps (0: off)", smooth)
    return PolishConfig(float(tol), p.get("max_rounds", PolishConfig.max_rounds), p.get("tries", PolishConfig.tries),
                        float(smooth))


def config_from_dict(d: dict, where: str = "config", base: Path | None = None) -> BuildConfig:
    """Validate a parsed config mapping; relative paths are taken relative to `base`."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a mapping of keys {sorted(_KEYS)}, got {type(d).__name__}")
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed keys are {sorted(_KEYS)}")
    base = Path(base) if base is not None else Path.cwd()
    kw: dict = {}
    grid = d.get("grid", {})
    if not isinstance(grid, dict) or set(grid) - {"vx", "vy"}:
        raise _err(where, "grid", "a mapping with keys vx and vy", grid)
    if "vx" in grid:
        kw["vx"] = _axis(where, "grid.vx", grid["vx"])
    if "vy" in grid:
        kw["vy"] = _axis(where, "grid.vy", grid["vy"])
    if "solver" in d:
        kw["solver"] = _dotted(where, "solver", d["solver"])
    if "solver_options" in d:
        so = d["solver_options"] if d["solver_options"] is not None else {}
        if not isinstance(so, dict) or not all(isinstance(k, str) for k in so):
            raise _err(where, "solver_options", "a mapping with string keys", so)
        kw["solver_options"] = dict(so)
    if "mirror" in d:
        if not isinstance(d["mirror"], bool):
            raise _err(where, "mirror", "true or false", d["mirror"])
        kw["mirror"] = d["mirror"]
    if "polish" in d and d["polish"] is not None:
        kw["polish"] = polish_config(d["polish"], where, "polish")
    for key in ("out", "build_dir"):
        if key in d and d[key] is not None:
            if not isinstance(d[key], str) or not d[key]:
                raise _err(where, key, "a path string", d[key])
            p = Path(d[key]).expanduser()
            kw[key] = p if p.is_absolute() else (base / p).resolve()
    if "out" in d and d["out"] is not None and not str(d["out"]).endswith(".npz"):
        raise _err(where, "out", "a path ending in .npz", d["out"])
    if "workers" in d and d["workers"] is not None:
        if not isinstance(d["workers"], int) or isinstance(d["workers"], bool) or d["workers"] < 0:
            raise _err(where, "workers", "an integer >= 0 (0: solve in this process) or null", d["workers"])
        kw["workers"] = d["workers"]
    if "max_attempts" in d:
        v = d["max_attempts"]
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise _err(where, "max_attempts", "an integer >= 1", v)
        kw["max_attempts"] = v
    if "ray_address" in d and d["ray_address"] is not None:
        if not isinstance(d["ray_address"], str) or not d["ray_address"]:
            raise _err(where, "ray_address", "an address string (e.g. 'auto' or 'ray://host:10001') or null",
                       d["ray_address"])
        kw["ray_address"] = d["ray_address"]
    return BuildConfig(**kw)


def load_config(path: str | Path) -> BuildConfig:
    """Read and validate a YAML build config; relative paths are relative to the file's folder."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"build config not found: {path}")
    try:
        d = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {e}") from e
    cfg = config_from_dict(d if d is not None else {}, str(path), path.resolve().parent)
    return cfg.replace(source=path.resolve())
