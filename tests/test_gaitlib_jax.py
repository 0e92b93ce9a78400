"""The JAX GaitLibrary: bilinear interpolation against SciPy's RegularGridInterpolator, exact at
grid points, the clamped flag, Bézier derivatives against finite differences, batched (vmap)
equals unbatched, no recompiles; the library file's loader (model hash, unsolved points).

The coefficient arrays are random (these tests check the math, not gaits)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from hzd_jax.gaitlib import bezier
from hzd_jax.gaitlib.library import Gait, GaitLibrary, load_library
from hzd_jax.gaitlib.record import COEF_FIELDS, COEF_SHAPES, GaitFileError, GaitRecord, save_library

VX = np.round(np.arange(-6, 13) * 0.1, 9)  # the paper's grid: 19 x 9
VY = np.round(np.arange(-4, 5) * 0.1, 9)


def _coefs(seed=0, n=len(VX), m=len(VY)):
    rng = np.random.default_rng(seed)
    return {k: rng.normal(0.0, 1.0, (n, m) + shp) for k, shp in COEF_SHAPES.items()}  # N(0, 1) entries


def _lib(coefs, dtype, vx=VX, vy=VY):
    return GaitLibrary({k: jnp.asarray(v, dtype) for k, v in coefs.items()}, tuple(vx), tuple(vy), 0.4, "h")


@pytest.fixture(scope="module")
def coefs():
    return _coefs()


def test_exact_at_grid_points_and_bilinear_between(coefs):
    with jax.enable_x64(True):
        lib = _lib(coefs, jnp.float64)
        interp = jax.jit(lambda vx, vy: lib.interpolate(vx, vy))
        for i in (0, 3, 9, 18):
            for j in (0, 4, 8):
                g, clamped = interp(VX[i], VY[j])
                assert not bool(clamped)
                for k in COEF_FIELDS:
                    np.testing.assert_allclose(getattr(g, k), coefs[k][i, j], rtol=0, atol=1e-12)
        # between grid points: SciPy's linear RegularGridInterpolator is the oracle
        rng = np.random.default_rng(1)
        pts = np.column_stack([rng.uniform(VX[0], VX[-1], 6), rng.uniform(VY[0], VY[-1], 6)])  # U over the grid
        for k in ("alpha", "ddq"):
            ref = RegularGridInterpolator((VX, VY), coefs[k], method="linear")(pts)
            got = np.stack([np.asarray(getattr(interp(a, b)[0], k)) for a, b in pts])
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_clamped_outside_grid(coefs):
    with jax.enable_x64(True):
        lib = _lib(coefs, jnp.float64)
        interp = jax.jit(lambda vx, vy: lib.interpolate(vx, vy))
        for (vx, vy), (cvx, cvy) in {(1.5, 0.0): (1.2, 0.0), (-0.9, -0.7): (-0.6, -0.4), (0.35, 0.55): (0.35, 0.4),
                                     (-2.0, 0.1): (-0.6, 0.1)}.items():
            g, clamped = interp(vx, vy)
            g0, c0 = interp(cvx, cvy)
            assert bool(clamped) and not bool(c0)
            np.testing.assert_allclose(g.alpha, g0.alpha, atol=1e-12)
        assert not bool(interp(1.2, 0.4)[1]) and not bool(interp(-0.6, -0.4)[1])  # the corners are inside
        # a one-value axis: the other speeds are outside
        one = {k: v[:, 4:5] for k, v in coefs.items()}
        lib1 = _lib(one, jnp.float64, VX, VY[4:5])
        g, c = lib1.interpolate(0.3, 0.0)
        assert not bool(c)
        np.testing.assert_allclose(g.u, one["u"][9, 0], atol=1e-12)
        g, c = lib1.interpolate(0.3, 0.2)
        assert bool(c)
        np.testing.assert_allclose(g.u, one["u"][9, 0], atol=1e-12)


def test_curve_derivatives_match_finite_differences(coefs):
    with jax.enable_x64(True):
        lib = _lib(coefs, jnp.float64)
        g, _ = lib.interpolate(0.27, -0.13)
        curve = jax.jit(lambda field, right, tau: g.curve(field, right, tau), static_argnums=0)
        h = 1e-5
        for field in ("alpha", "ddq", "p_xy", "lam"):
            for right in (False, True):
                for tau in (0.05, 0.3, 0.71, 0.95):
                    y, dy, ddy = curve(field, right, tau)
                    yp, dyp, _ = curve(field, right, tau + h)
                    ym, dym, _ = curve(field, right, tau - h)
                    np.testing.assert_allclose(dy, (yp - ym) / (2 * h), rtol=1e-6, atol=1e-6)
                    np.testing.assert_allclose(ddy, (dyp - dym) / (2 * h), rtol=1e-6, atol=1e-5)
                    # the value is the Bernstein sum of the stance domain's coefficients
                    c = np.asarray(getattr(g, field))[int(right)]
                    from math import comb

                    b = np.array([comb(6, k) * tau ** k * (1 - tau) ** (6 - k) for k in range(7)])
                    np.testing.assert_allclose(y, c @ b, atol=1e-12)
        # tau is clipped to [0, 1]: the curve holds its end values outside the step
        y1, _, _ = curve("alpha", False, 1.0)
        y2, _, _ = curve("alpha", False, 1.3)
        np.testing.assert_allclose(y2, y1, atol=0)
        np.testing.assert_allclose(y1, np.asarray(g.alpha)[0, :, -1], atol=1e-12)


def test_bezier_fit_recovers_polynomial():
    rng = np.random.default_rng(2)
    alpha = rng.normal(size=(3, 7))  # N(0, 1) coefficients
    tau = np.linspace(0, 1, 25)
    y = np.stack([bezier.evaluate(alpha, t) for t in tau], -1)
    fit, err = bezier.fit(tau, y)
    np.testing.assert_allclose(fit, alpha, atol=1e-9)
    assert err < 1e-12


def test_batched_equals_unbatched_without_recompiles(coefs):
    lib = _lib(coefs, jnp.float32)

    def f(lib, vx, vy, right, tau):
        g, clamped = lib.interpolate(vx, vy)
        y, dy, ddy = g.curve("alpha", right, tau)
        a, _, _ = g.curve("ddq", right, tau)
        return y, dy, ddy, a, clamped

    single = jax.jit(f)
    batched = jax.jit(jax.vmap(f, in_axes=(None, 0, 0, 0, 0)))
    rng = np.random.default_rng(3)
    n = 16
    vx = rng.uniform(-0.8, 1.4, n).astype(np.float32)  # U, partly outside the grid
    vy = rng.uniform(-0.5, 0.5, n).astype(np.float32)
    right = rng.integers(0, 2, n).astype(bool)
    tau = rng.uniform(0, 1, n).astype(np.float32)
    out_b = batched(lib, vx, vy, right, tau)
    for b in range(n):
        out_1 = single(lib, jnp.float32(vx[b]), jnp.float32(vy[b]), jnp.bool_(right[b]), jnp.float32(tau[b]))
        for x1, xb in zip(out_1, out_b):
            np.testing.assert_allclose(np.asarray(x1), np.asarray(xb)[b], rtol=1e-6, atol=1e-5)
    assert out_b[0].dtype == jnp.float32 and out_b[0].shape == (n, 9) and out_b[3].shape == (n, 22)
    assert out_b[4].any() and not out_b[4].all()
    # one compile for all speeds: the grid is static, the coefficients traced
    assert single._cache_size() == 1 and batched._cache_size() == 1
    lib2 = _lib(_coefs(seed=5), jnp.float32)  # other coefficients, same grid: no recompile
    single(lib2, jnp.float32(0.1), jnp.float32(0.0), jnp.bool_(False), jnp.float32(0.5))
    assert single._cache_size() == 1


# ----------------------------------------------------------------------------- the library file
def _records(coefs, n, m):
    out = {}
    for i in range(n):
        for j in range(m):
            kw = {k: coefs[k][i, j] for k in COEF_FIELDS}
            out[(i, j)] = GaitRecord(vx=float(VX[i]), vy=float(VY[j]), x0=np.zeros((2, 45)), t=np.zeros((2, 3)),
                                     qpos=np.zeros((2, 3, 23)), qvel=np.zeros((2, 3, 22)), qacc=np.zeros((2, 3, 22)),
                                     ctrl=np.zeros((2, 3, 10)), wrench=np.zeros((2, 3, 7)),
                                     stats={"success": True, "iterations": 10 * i + j, "objective": 1.0,
                                            "seconds": 2.0, "status": "Solve_Succeeded"}, meta={}, **kw)
    return out


def test_library_file_round_trip_and_refusals(tmp_path, coefs):
    n, m = 4, 3
    small = {k: v[:n, :m] for k, v in coefs.items()}
    recs = _records(small, n, m)
    p = save_library(tmp_path / "lib.npz", VX[:n], VY[:m], recs, {"model_hash": "a" * 64})
    with jax.enable_x64(True):
        lib = load_library(p, "a" * 64, dtype=jnp.float64)
        assert lib.shape == (n, m) and lib.vx_axis == tuple(VX[:n]) and lib.step_time == 0.4
        for k in COEF_FIELDS:
            np.testing.assert_array_equal(np.asarray(lib.coefs[k]), small[k])
    assert load_library(p).coefs["alpha"].dtype == jnp.float32  # the fast path
    with pytest.raises(GaitFileError, match="built for model aaaaaaaaaaaa.*rebuild"):
        load_library(p, "b" * 64)
    recs[(1, 2)] = None
    p2 = save_library(tmp_path / "lib2.npz", VX[:n], VY[:m], recs, {"model_hash": "a" * 64})
    with pytest.raises(GaitFileError, match=r"1 grid points are not solved.*-0\.5, 0\.4|not solved"):
        load_library(p2)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(GaitFileError, match="junk.npz"):
        load_library(tmp_path / "junk.npz")
