"""`hzd gaits build/info/plot` and the Fig. 4/5 plotting: JSON summaries, exit codes, input
validation, and the plotted values (Bézier end points equal the first/last coefficients).

The build here uses the orchestration test double of tests/test_gaitlib_build.py (the real
solver's end-to-end build is tests/test_gaitlib_real.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hzd_jax import cli
from hzd_jax.gaitlib.plots import plot_library
from hzd_jax.gaitlib.record import load_library_arrays
from hzd_jax.model import spec

ROOT = Path(__file__).resolve().parents[1]


def _hzd(*args, timeout=300):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "hzd_jax.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


@pytest.fixture(scope="module")
def double_library(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    cfg = d / "lib.yaml"
    cfg.write_text("grid:\n  vx: [-0.1, 0.2, 0.1]\n  vy: [-0.1, 0.1, 0.1]\n"
                   "solver: tests.test_gaitlib_build:double_solver\n"
                   "solver_options:\n  fail: [[0.2, 0.1, always]]\nout: lib.npz\nworkers: 0\n")
    r = _hzd("gaits", "build", str(cfg), "--json")
    return d, r


def test_build_and_info_json(double_library):
    d, r = double_library
    assert r.returncode == 1, r.stderr  # one gait failed -> exit 1
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["count"] == 12 and s["solved"] == 11 and s["failed"] == [[0.2, 0.1]]
    assert "cold" in r.stderr and "converged: 11/12" in r.stdout
    run = load_library_arrays(d / "lib.npz")[1]["build"]["run"]  # the library records the command that made it
    assert run["command"] == f"hzd gaits build {d / 'lib.yaml'}" and run["wall_seconds"] > 0
    r = _hzd("gaits", "info", str(d / "lib.npz"), "--json")
    assert r.returncode == 0, r.stderr
    i = json.loads(r.stdout.strip().splitlines()[-1])
    assert i["vx"] == [-0.1, 0.0, 0.1, 0.2] and i["vy"] == [-0.1, 0.0, 0.1]
    assert (i["count"], i["solved"], i["failed"]) == (12, 11, [[0.2, 0.1]])
    for k in ("iterations", "seconds", "objective"):
        assert set(i[k]) >= {"median", "p90", "max"} and i[k]["n"] == 11
    assert i["iterations"]["max"] == 40.0  # the double's cold start
    assert i["attempts"]["max"] == 3 and [0.2, 0.1] in i["retried"]
    assert i["built_by"]["command"] == run["command"] and f"built by: {run['command']}" in r.stdout


def test_bad_inputs_are_one_clear_line(tmp_path, capsys):
    assert cli.main(["gaits", "info", str(tmp_path / "none.npz")]) == 2
    assert "none.npz" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid:\n  vx: [0.0, 1.0, 0.3]\n")
    assert cli.main(["gaits", "build", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "grid.vx" in err and "Traceback" not in err
    assert cli.main(["gaits", "build", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err


def test_plot_values_and_validation(double_library, tmp_path):
    d, _ = double_library
    s = plot_library(d / "lib.npz", tmp_path / "figs")
    for f in s["files"]:
        assert Path(f).stat().st_size > 1000
    data = np.load(tmp_path / "figs" / "figures_data.npz")
    arrays, _ = load_library_arrays(d / "lib.npz")
    solved = arrays["solved"]
    # Bézier end points: y(0) = alpha[0], y(1) = alpha[6]; tau = 0.5 is the Bernstein-weighted mean
    k = spec.OUTPUT_NAMES.index("swing_leg_length")
    np.testing.assert_allclose(data["swing_leg_length"][0][solved], arrays["alpha"][..., 0, k, 0][solved])
    np.testing.assert_allclose(data["swing_leg_length"][-1][solved], arrays["alpha"][..., 0, k, 6][solved])
    w = np.array([1, 6, 15, 20, 15, 6, 1]) / 64.0
    np.testing.assert_allclose(data["base_y_acceleration"][2][solved], (arrays["ddq"][..., 0, 1, :] @ w)[solved])
    assert np.isnan(data["swing_hip_roll"][:, 3, 2]).all()  # the failed gait is blank
    # validation: a single gait cannot be plotted over speeds; a non-library file is refused
    from hzd_jax.gaitlib.record import save_library

    one = save_library(tmp_path / "one.npz", [0.0], [0.0], {}, {"model_hash": "x"})
    with pytest.raises(ValueError, match="at least 2 speeds on one axis"):
        plot_library(one, tmp_path / "o")
    two = save_library(tmp_path / "two.npz", [0.0, 0.1], [0.0, 0.1], {}, {"model_hash": "x"})
    with pytest.raises(ValueError, match="no solved gait"):
        plot_library(two, tmp_path / "o")
    # one row of speeds (vy = 0.1 only): line plots; the data are the same Bézier values
    row = {k: v[:, 2:3] for k, v in arrays.items() if k in ("alpha", "ddq", "p_xy", "v_xy", "u", "lam", "x0")}
    from hzd_jax.gaitlib.record import GaitRecord

    def _rec(i):
        z = np.zeros
        return GaitRecord(vx=float(arrays["vx_axis"][i]), vy=0.1, t=z((2, 3)), qpos=z((2, 3, 23)), qvel=z((2, 3, 22)),
                          qacc=z((2, 3, 22)), ctrl=z((2, 3, 10)), wrench=z((2, 3, 7)), stats={"success": True},
                          meta={}, **{k: row[k][i, 0] for k in row})
    p = save_library(tmp_path / "row.npz", arrays["vx_axis"][:3], [0.1], {(i, 0): _rec(i) for i in range(3)},
                     {"model_hash": "x"})
    s = plot_library(p, tmp_path / "row")
    row_data = np.load(tmp_path / "row" / "figures_data.npz")
    np.testing.assert_allclose(row_data["swing_leg_length"][:, :, 0], data["swing_leg_length"][:, :3, 2])
    assert Path(s["files"][0]).stat().st_size > 1000
    r = _hzd("gaits", "plot", str(tmp_path / "nothing.npz"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "nothing.npz" in r.stderr
