"""The `hzd` entry point: subcommands, --json summaries as the last line, clear errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hzd_jax import cli


def _run(*args, timeout=300):
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", *args], capture_output=True, text=True, timeout=timeout)
    return r


def test_model_info_json():
    r = _run("model", "info", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert (s["nq"], s["nv"], s["nu"]) == (23, 22, 10)
    assert s["mass"] == pytest.approx(34.68, abs=0.01)
    assert s["springs"]["shin"]["stiffness"] == 2300.0 and s["springs"]["heel_spring"]["stiffness"] == 2000.0
    assert s["constraint_residual"] < 1e-3


def test_stand_json_mujoco():
    r = _run("stand", "--seconds", "0.5", "--engine", "mujoco", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["survived"] is True and s["pelvis_height_min"] > 0.9 and s["constraint_residual_max"] < 1e-3


def test_bad_input_is_one_clear_line(capsys):
    assert cli.main(["model", "build", "--urdf", "/nonexistent/cassie.urdf"]) == 2
    err = capsys.readouterr().err
    assert "/nonexistent/cassie.urdf" in err and "Traceback" not in err
    with pytest.raises(SystemExit):
        cli.main(["stand", "--engine", "bullet"])
