"""Quiet MJX import: mujoco.mjx.warp print()s "Failed to import warp: ..." and "Failed to import
mujoco_warp: ..." to stdout when the optional Warp backend is not installed (it is not used here: MJX
runs its JAX implementation). `install()` (run by `import hzd_jax`) wraps that one module's import so
those two lines are dropped; any other output of the import is passed on."""

from __future__ import annotations

import contextlib
import importlib.abc
import io
import sys

MODULE = "mujoco.mjx.warp"
DROPPED = ("Failed to import warp:", "Failed to import mujoco_warp:")


class _QuietLoader(importlib.abc.Loader):
    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        buf = io.StringIO()
        try:
            with contextlib.redirect_stdout(buf):
                self._loader.exec_module(module)
        finally:
            rest = [s for s in buf.getvalue().splitlines(True) if not s.startswith(DROPPED)]
            if rest:
                sys.stdout.write("".join(rest))


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name != MODULE:
            return None
        for f in sys.meta_path:
            if f is self or not hasattr(f, "find_spec"):
                continue
            spec = f.find_spec(name, path, target)
            if spec is not None:
                if spec.loader is not None:
                    spec.loader = _QuietLoader(spec.loader)
                return spec
        return None


def install() -> None:
    """Drop the two Warp lines of MJX's import (no effect once mujoco.mjx is imported)."""
    if MODULE not in sys.modules and not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
