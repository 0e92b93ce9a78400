"""What every subcommand prints: the human summary, then (with --json) one strict-JSON line last;
and how a bad-input error becomes one line on stderr. Imported by hzd_jax.cli and by the commands."""

from __future__ import annotations

import json
import math
import sys


def json_safe(x):
    """x with NumPy scalars/arrays as Python values and non-finite floats as None (strict JSON)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if hasattr(x, "tolist"):  # NumPy / JAX arrays and scalars
        return json_safe(x.tolist())
    try:
        return json_safe(float(x))
    except (TypeError, ValueError):
        return str(x)


def json_line(summary: dict) -> str:
    """The summary as one line of strict JSON (no NaN / Infinity: those become null)."""
    return json.dumps(json_safe(summary), sort_keys=True, allow_nan=False)


def emit(summary: dict, as_json: bool, human: str | None = None) -> None:
    """Print the human summary, then (with --json) the JSON summary as the last line."""
    if human:
        print(human)
    if as_json:
        print(json_line(summary))


# errors that are the user's input, not a bug: reported as one line, exit 2
BAD_INPUT = (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)


def one_line(e: BaseException) -> str:
    """The error as one line (a multi-line message is joined)."""
    return " ".join(str(e).split()) or type(e).__name__


def run_reporting(func, args) -> int:
    """func(args) as an exit code; a bad-input error becomes `hzd: error: <one line>` on stderr, exit 2."""
    try:
        return int(func(args) or 0)
    except BAD_INPUT as e:
        print(f"hzd: error: {one_line(e)}", file=sys.stderr)
        return 2
