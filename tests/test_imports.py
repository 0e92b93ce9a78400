"""Imports follow the data flow: every import inside the package (deferred ones in functions included)
goes to the same or a lower layer, so there are no cycles and nothing imports upward; the online path
(control, lab, sim) imports without casadi."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "hzd_jax"

#: Layers, lowest first: leaf helpers (errors, quiet imports, XLA flags) -> model -> the interface -> the rollout engine -> the gait-library contract ->
#: gait optimization -> the library build -> control -> lab -> tuning -> commands -> CLI.
LAYERS = [
    {"hzd_jax._quiet", "hzd_jax.errors", "hzd_jax.xla_flags"},
    {"hzd_jax.strict_yaml", "hzd_jax"},
    {"hzd_jax.model"},
    {"hzd_jax.interface"},
    {"hzd_jax.sim"},
    {"hzd_jax.gaitlib"},
    {"hzd_jax.gait"},
    {"hzd_jax.gaitbuild"},
    {"hzd_jax.control"},
    {"hzd_jax.lab"},
    {"hzd_jax.tune"},
    {"hzd_jax.commands"},
    {"hzd_jax.cli"},
]


def unit(module: str) -> str:
    """The layer unit of a module: hzd_jax.<sub> for a subpackage or top-level module."""
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else parts[0]


def layer(module: str) -> int:
    u = unit(module)
    for i, names in enumerate(LAYERS):
        if u in names:
            return i
    raise AssertionError(f"{u} has no layer in tests/test_imports.py LAYERS: place it in the data flow")


def imports_of(path: Path) -> list[tuple[str, int]]:
    """(imported hzd_jax module, line) of every import statement in a file, wherever it stands."""
    rel = path.relative_to(PKG.parent).with_suffix("")
    mod = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.startswith("hzd_jax")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("hzd_jax"):
                if node.module is None or target == "hzd_jax":  # `from . import x`: x is a module
                    out += [(f"{target}.{a.name}", node.lineno) for a in node.names]
                else:
                    out.append((target, node.lineno))
    return out


def test_no_upward_imports():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG.parent).with_suffix("")
        me = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        for target, line in imports_of(path):
            if unit(target) == unit(me) or unit(target) == "hzd_jax":
                continue
            if layer(target) > layer(me) or (layer(target) == layer(me)):
                bad.append(f"{path.relative_to(PKG.parent)}:{line}: {unit(me)} imports {target}")
    assert not bad, "imports against the data flow:\n" + "\n".join(bad)


def test_the_checker_sees_an_upward_import(tmp_path):
    """The parser finds deferred, relative imports (the check above can fail)."""
    f = PKG / "model" / "_probe_upward_tmp.py"
    f.write_text("def f():\n    from ..lab import sweep\n    return sweep\n")
    try:
        found = imports_of(f)
    finally:
        f.unlink()
    assert found == [("hzd_jax.lab", 2)] and layer("hzd_jax.lab") > layer("hzd_jax.model.x")


def test_online_path_imports_without_casadi():
    code = ("import sys, importlib; sys.modules['casadi'] = None\n"
            "for m in ('hzd_jax.control.controller', 'hzd_jax.control.lab_adapter', 'hzd_jax.lab.sweep',\n"
            "          'hzd_jax.lab.report', 'hzd_jax.sim.engine', 'hzd_jax.commands.walk'):\n"
            "    importlib.import_module(m)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       cwd=PKG.parent)
    assert r.returncode == 0, r.stderr
