"""Checks of command-line values made before any work starts: numbers (finite, in range), output
paths (writable, of the right kind) and commanded speeds (inside the gait library's box). Each
failure is an hzd_jax.errors.InputError / OutputPathError naming the option and the value."""

from __future__ import annotations

import math
import os
from pathlib import Path

from ..errors import InputError, OutputPathError

MAX_SECONDS = 600.0  # [s] simulated time of one `hzd walk` / `hzd stand` (the record grows with it)


def number(value, name: str, low: float = -math.inf, high: float = math.inf, low_open: bool = False,
           what: str = "a number") -> float:
    """value as a finite float in [low, high] ((low, high] with low_open), else InputError naming `name`."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    ok = math.isfinite(x) and (x > low if low_open else x >= low) and x <= high
    if not ok:
        lo = "(" if low_open else "["
        rng = f" in {lo}{low:g}, {high:g}]" if (math.isfinite(low) or math.isfinite(high)) else ""
        raise InputError(f"{name}: expected {what}, finite{rng}, got {value!r}")
    return x


def seconds(value, name: str = "--seconds", high: float = MAX_SECONDS) -> float:
    """Simulated time: finite, > 0 and at most `high` [s]."""
    return number(value, name, 0.0, high, low_open=True, what="a simulated time [s]")


def positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(f"{name}: expected an integer >= 1, got {value!r}")
    return value


def _writable_dir(d: Path, name: str, shown: Path) -> None:
    """d (an existing folder, or the nearest existing ancestor of one to be created) must be writable."""
    p = d
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise OutputPathError(f"{name}: {shown}: {p} is a file, expected a folder")
    if not os.access(p, os.W_OK | os.X_OK):
        raise OutputPathError(f"{name}: {shown}: folder {p} is not writable")


def out_file(path, name: str = "--out") -> Path:
    """An output file path: not a folder, in a folder that exists or can be created, writable."""
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputPathError(f"{name}: {p} is a folder, expected a file path")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{name}: {p} exists and is not writable")
    _writable_dir(p.parent if str(p.parent) else Path("."), name, p)
    return p


def out_dir(path, name: str = "--out") -> Path:
    """An output folder: a folder (existing or to be created) that is writable, not a file."""
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{name}: {p} is a file, expected a folder")
    _writable_dir(p, name, p)
    return p


def speed_in_box(vx: float, vy: float, vx_axis, vy_axis, name: str = "--vx/--vy", tol: float = 1e-6) -> None:
    """InputError unless (vx, vy) is finite and inside the library's speed box [vx_axis] x [vy_axis]."""
    if not (math.isfinite(float(vx)) and math.isfinite(float(vy))):
        raise InputError(f"{name}: expected a finite commanded speed [m/s], got ({float(vx)}, {float(vy)})")
    vx, vy = float(vx), float(vy)
    lo_x, hi_x, lo_y, hi_y = float(min(vx_axis)), float(max(vx_axis)), float(min(vy_axis)), float(max(vy_axis))
    if not (lo_x - tol <= vx <= hi_x + tol and lo_y - tol <= vy <= hi_y + tol):
        raise InputError(f"{name}: commanded speed ({vx:g}, {vy:g}) m/s is outside the gait library's box "
                         f"vx in [{lo_x:g}, {hi_x:g}], vy in [{lo_y:g}, {hi_y:g}] m/s; expected a speed inside it")
