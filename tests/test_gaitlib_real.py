"""End to end with the project's optimizer (hzd_jax.gait.optimize:solve_gait): a tiny real
build (2 x 1 gaits, one solver process) and, when it exists, the shipped library.

Slow (a cold solve builds the NLP, about a minute on 2 cores): run with `-m slow`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hzd_jax.gaitbuild import build as B
from hzd_jax.gaitbuild.config import BuildConfig, GridAxis
from hzd_jax.gaitlib.record import COEF_FIELDS, GaitRecord, load_library_arrays

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pytest.importorskip("casadi")
    d = tmp_path_factory.mktemp("real")
    cfg = BuildConfig(vx=GridAxis(0.0, 0.1, 0.1), vy=GridAxis(0.0, 0.0, 0.1), out=d / "tiny.npz", workers=1)
    return cfg, B.build(cfg)


def test_tiny_real_build(tiny):
    cfg, s = tiny
    assert s["count"] == 2 and s["solved"] == 2, s["failed"]
    assert s["executor"] == "processes" and s["solver"] == "hzd_jax.gait.optimize:solve_gait"
    bd = cfg.resolved_build_dir
    st0 = json.loads(B.status_path(bd, 0.0, 0.0).read_text())
    st1 = json.loads(B.status_path(bd, 0.1, 0.0).read_text())
    assert st0["attempts"][-1]["warm_from"] is None and st0["solved"]
    assert st1["attempts"][0]["warm_from"] == [0.0, 0.0]  # continuation from the solved neighbour
    arrays, meta = load_library_arrays(cfg.out)
    from hzd_jax.model.assets import file_hash

    assert meta["model_hash"] == file_hash() and meta["cost_weights"] is not None
    for i, vx in enumerate((0.0, 0.1)):
        rec = GaitRecord.load(B.gait_path(bd, vx, 0.0))
        assert rec.stats["success"] and rec.stats["max_constraint_violation"] < 1e-5
        for k in COEF_FIELDS:
            np.testing.assert_array_equal(arrays[k][i, 0], getattr(rec, k))
        assert arrays["stat_iterations"][i, 0] == rec.stats["iterations"]
        assert arrays["stat_objective"][i, 0] == pytest.approx(rec.stats["objective"])
        # the library's gait walks at its speed: mean pelvis x velocity over the step ~ vx
        assert np.mean(rec.v_xy[0, 0]) == pytest.approx(vx, abs=0.05)


def test_tiny_real_library_interpolates(tiny):
    import jax
    import jax.numpy as jnp

    from hzd_jax.gaitlib.library import load_library
    from hzd_jax.model.assets import file_hash

    cfg, _ = tiny
    with jax.enable_x64(True):
        lib = load_library(cfg.out, file_hash(), dtype=jnp.float64)
        arrays, _ = load_library_arrays(cfg.out)
        g, clamped = jax.jit(lambda a, b: lib.interpolate(a, b))(0.025, 0.0)
        assert not bool(clamped)
        np.testing.assert_allclose(g.alpha, 0.75 * arrays["alpha"][0, 0] + 0.25 * arrays["alpha"][1, 0], atol=1e-12)
        assert bool(lib.interpolate(0.05, 0.1)[1])  # vy = 0.1 is off this one-row grid


def test_tiny_real_library_plots(tiny, tmp_path):
    from hzd_jax.gaitlib.plots import plot_library
    from hzd_jax.model import spec

    cfg, _ = tiny
    r = plot_library(cfg.out, tmp_path)
    assert r["solved"] == 2 and all((tmp_path / f).exists() for f in ("fig4_outputs.png", "fig5_base_acceleration.png"))
    data = np.load(tmp_path / "figures_data.npz")
    arrays, _ = load_library_arrays(cfg.out)
    k = spec.OUTPUT_NAMES.index("swing_leg_length")
    np.testing.assert_allclose(data["swing_leg_length"][0], arrays["alpha"][:, :, 0, k, 0])
    np.testing.assert_allclose(data["swing_leg_length"][-1], arrays["alpha"][:, :, 0, k, 6])
    # the swing leg is shortened mid-step (foot clearance, Table I) against lift-off
    assert (data["swing_leg_length"][2] < data["swing_leg_length"][0] - 0.03).all()


def test_shipped_library_summary_and_plots(tmp_path):
    from hzd_jax.gaitlib.library import default_library_path, load_library
    from hzd_jax.gaitlib.plots import plot_library
    from hzd_jax.gaitlib.summary import library_file_summary
    from hzd_jax.model.assets import file_hash

    p = default_library_path()
    if not p.exists():
        pytest.skip(f"{p} has not been built yet")
    s = library_file_summary(p, file_hash())
    assert s["count"] == 171 and s["vx"][0] == -0.6 and s["vy"][-1] == 0.4
    assert s["solver"] == "hzd_jax.gait.optimize:solve_gait"
    if s["solved"] == s["count"]:
        load_library(p, file_hash())
    r = plot_library(p, tmp_path)
    data = np.load(tmp_path / "figures_data.npz")
    arrays, _ = load_library_arrays(p)
    k = 4  # swing_leg_length
    ok = arrays["solved"]
    np.testing.assert_allclose(data["swing_leg_length"][0][ok], arrays["alpha"][..., 0, k, 0][ok])
    assert r["solved"] == s["solved"]
