"""Gait certificates (hzd_jax.lab.certify, hzd_jax.lab.poincare) and the smoothness criterion
(hzd_jax.gaitlib.smoothness). Fast tier: analytic cases and the file format; slow tier: rollouts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SINGLE = ROOT / "gaits" / "single"


# ----------------------------------------------------------------------------- smoothness
def _smooth_grid(n=7, m=5, seed=0):
    """Coefficient arrays that are smooth (quadratic) functions of (vx, vy), with random per-entry weights."""
    from hzd_jax.gaitlib.record import COEF_SHAPES

    rng = np.random.default_rng(seed)
    vx, vy = np.linspace(-0.6, 1.2, n), np.linspace(-0.4, 0.4, m)
    X, Y = np.meshgrid(vx, vy, indexing="ij")
    coefs = {}
    for f, shp in COEF_SHAPES.items():
        a, b, c, d = (rng.normal(size=shp) for _ in range(4))
        coefs[f] = (a[None, None] + b[None, None] * X[..., None, None, None] + c[None, None] * Y[..., None, None, None]
                    + 0.3 * d[None, None] * (X ** 2 + Y * X)[..., None, None, None])
    return coefs, np.ones((n, m), bool), 1.0 + 0.2 * X ** 2 + 0.1 * Y ** 2


def test_smoothness_finds_a_planted_outlier_and_nothing_on_a_smooth_grid():
    from hzd_jax.gaitlib.smoothness import DEFAULT_THRESHOLD, smoothness

    coefs, solved, obj = _smooth_grid()
    s = smoothness(coefs, solved, obj)
    assert s["outliers"] == []
    assert np.nanmax(s["deviation"]) < 0.5 * DEFAULT_THRESHOLD  # second differences of a quadratic: small
    assert np.nanmax(np.abs(s["objective_deviation"])) < 0.02
    for ij in ((3, 2), (6, 1)):  # interior, and on the vx = max edge (judged along vy only)
        bad = {k: v.copy() for k, v in coefs.items()}
        bad["alpha"][ij] += 4.0 * s["scale"]["alpha"] * np.sign(np.random.default_rng(1).normal(size=bad["alpha"][ij].shape))
        o = smoothness(bad, solved, obj)
        assert o["outliers"] == [ij] and o["worst_field"][ij] == "alpha"
    # an unsolved gait is neither judged nor used as a neighbour
    solved2 = solved.copy()
    solved2[3, 2] = False
    bad["alpha"][3, 2] = np.nan
    assert (3, 2) not in smoothness(bad, solved2)["outliers"]


def test_smooth_outliers_of_polish_use_the_same_criterion():
    from hzd_jax.gaitbuild.polish import _other_side_first, smooth_outliers

    coefs, solved, _ = _smooth_grid(5, 4)
    per = {(i, j): {f: coefs[f][i, j] for f in coefs} for i in range(5) for j in range(4)}
    assert smooth_outliers(per, (5, 4), 2.0) == {}
    per[(2, 1)]["lam"] = per[(2, 1)]["lam"] + 50.0
    assert list(smooth_outliers(per, (5, 4), 2.0)) == [(2, 1)]
    assert smooth_outliers(per, (5, 4), 0.0) == {}  # off
    # warm starts from the other side: the neighbour opposite to continuation's source first, that source last
    assert _other_side_first((2, 1), (1, 1), [(1, 1), (2, 0), (3, 1), (2, 2)]) == [(3, 1), (2, 0), (2, 2), (1, 1)]


# ----------------------------------------------------------------------------- Poincaré machinery
@pytest.fixture(scope="module")
def charts():
    from hzd_jax.gaitlib.record import GaitRecord
    from hzd_jax.lab.poincare import Chart
    from hzd_jax.model import assets

    m = assets.load_model("flat")
    r = GaitRecord.load(SINGLE / "gait_vx+0.50_vy+0.00.npz")
    zl = (r.x0[0, :23], r.x0[0, 23:], np.array([0.5, 0.0, 0.55, 0.1, 0.01, -0.01]))
    zr = (r.x0[1, :23], r.x0[1, 23:], np.array([0.5, 0.0, 0.55, -0.1, 0.0, 0.02]))
    return m, Chart.at(m, "left", *zl), Chart.at(m, "right", *zr)


def test_perturbations_are_feasible_and_measured(charts):
    from hzd_jax.lab.poincare import _constraints, default_eps, perturbations

    m, ch, _ = charts
    import mujoco

    assert (ch.dim, ch.n_pos, ch.n_vel) == (36, 15, 15)
    assert np.allclose(ch.E.T @ ch.E, np.eye(36), atol=1e-10)
    d = mujoco.MjData(m)
    d.qpos[:] = ch.q
    phi0, _, Jv0 = _constraints(m, d, "left")
    eps = default_eps(ch)
    pts = perturbations(ch, eps)
    C = []
    for q, qd, c in pts:
        d.qpos[:] = q
        phi, _, Jv = _constraints(m, d, "left")
        assert np.abs(phi - phi0).max() < 1e-10  # stance sole height, pitch and both rods kept
        assert np.abs(Jv @ qd - Jv0 @ ch.qd).max() < 1e-10  # stance sole and rod velocities kept
        C.append(ch.coords(q, qd, c)[0])
    dI = np.array(C)[0::2] - np.array(C)[1::2]
    assert np.allclose(np.diag(dI), 2 * eps, rtol=1e-3)  # the projection moves a step by < 0.1 %


def test_poincare_machinery_recovers_a_linear_maps_eigenvalues(charts):
    """A known linear stride map fed through the perturbations, the charts, the differences and the eigen-solve."""
    from hzd_jax.lab.poincare import default_eps, jacobian, perturbations, stride_spectrum

    _, L, R = charts
    rng = np.random.default_rng(3)
    n = 36
    lam = rng.uniform(-0.3, 0.3, n)
    S = np.linalg.qr(rng.normal(size=(n, n)))[0]  # orthogonal: the eigenvalues are well conditioned
    # a real matrix with these eigenvalues: block-diagonal real form, conjugated by S
    D = np.diag(np.r_[0.83, -0.6, 0.0, 0.0, lam[4:]])
    D[2:4, 2:4] = [[0.5, 0.4], [-0.4, 0.5]]
    A_total = S @ D @ S.T
    B = rng.normal(size=(n, n)) + 3 * np.eye(n)  # left step; the right step is A_total B^-1
    maps = {"left": (L, R, B), "right": (R, L, A_total @ np.linalg.inv(B))}
    J = {}
    for side, (ch, nxt, A) in maps.items():
        pts = perturbations(ch, default_eps(ch))
        c_in = np.array([ch.coords(*p)[0] for p in pts])
        outs = [nxt.point(A @ a, project=False) for a in c_in]  # the "rollout": the map in coordinates
        c_out = np.array([nxt.coords(*o)[0] for o in outs])
        J[side] = jacobian(c_in, c_out)
        # exact up to the charts' second-order terms, which central differences leave at O(eps^2) ~ 1e-5
        assert np.abs(J[side] - A).max() < 1e-4 * np.abs(A).max()
    sp = stride_spectrum(J["left"], J["right"])
    assert abs(sp["spectral_radius"] - 0.83) < 1e-3
    got = sorted(np.abs(sp["all"]))[::-1][:4]
    assert np.allclose(got, [0.83, np.hypot(0.5, 0.4), np.hypot(0.5, 0.4), 0.6], atol=1e-3)


def test_timing_term_recovers_the_average_slope_of_a_quantized_map():
    """A scalar sampled map with an impact quantized to whole control steps, z' = a z + b M(z), M = ceil(s0 + c z):
    J_fixed = a (impact step held), dtau = c, the images at M -/+ 1 differ by 2 b; the timing Jacobian a + b c is
    the rate at which iterating the real (quantized) map contracts a deviation, while a alone is not."""
    from hzd_jax.lab.poincare import timing_jacobian

    a, b, c, s0 = 0.95, -5e-4, 300.0, 0.37
    f = lambda z: a * z + b * np.ceil(s0 + c * z)  # noqa: E731
    J = timing_jacobian(np.array([[a]]), np.array([c]), [-b], [b])  # images at M -/+ 1 about that at M (0)
    assert J[0, 0] == pytest.approx(a + b * c)
    # the real map jitters about the fixed point of its average a z + b (s0 + c z + 1/2), by ~|b| / (1 - a - b c)
    z_bar = b * (s0 + 0.5) / (1 - a - b * c)
    z, dev = z_bar + 1.0, []
    for _ in range(11):
        z = f(z)
        dev.append(abs(z - z_bar))
    rate = (dev[10] / dev[0]) ** (1 / 10)
    assert abs(rate - (a + b * c)) < 0.02 and abs(rate - a) > 0.1


def test_crossing_gradient_handles_impacts_from_the_time_fallback():
    """An affine crossing time t = t0 + g . c, read from paired (+, -) perturbations whose impacts came from the
    guard (both, one of the two, or neither: then the time fallback fixed the impact and the time does not
    move): the gradient is g where a pair has a guard impact (central or one-sided against the unperturbed
    rollout) and 0 where neither has; the fallback rollouts' (meaningless) crossing times do not enter."""
    from hzd_jax.lab.poincare import crossing_gradient

    rng = np.random.default_rng(0)
    n, t0 = 5, 281.3
    g = rng.normal(size=n) * 300
    c0 = rng.normal(size=n) * 1e-4
    c_in = np.repeat(c0[None], 2 * n, axis=0)
    for i in range(n):
        c_in[2 * i, i] += 0.01
        c_in[2 * i + 1, i] -= 0.01
    c_in += rng.normal(size=c_in.shape) * 1e-4  # measured, not exactly +- eps e_i
    t = t0 + (c_in - c0) @ g
    guard = np.array([1, 1, 1, 0, 0, 1, 0, 0, 1, 1], bool)  # pair 3 (index 3) neither
    t[~guard] = 1e6
    want = np.linalg.solve(np.array([c_in[0] - c_in[1], c_in[2] - c0, c_in[5] - c0, c_in[6] - c_in[7],
                                     c_in[8] - c_in[9]]), np.array([t[0] - t[1], t[2] - t0, t[5] - t0, 0.0, t[8] - t[9]]))
    got = crossing_gradient(c_in, t, guard, c0, t0)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    ok = np.array([0, 1, 2, 4])
    np.testing.assert_allclose(got[ok], g[ok], rtol=1e-6, atol=0.5)  # affine: exact where a guard impact was seen
    assert abs(got[3]) < 0.02 * np.abs(g).max()  # 0 up to the off-diagonal parts of the measured inputs
    full = crossing_gradient(c_in, t0 + (c_in - c0) @ g, np.ones(2 * n, bool), c0, t0)
    np.testing.assert_allclose(full, g, rtol=1e-9)


def test_gait_curve_tangent_at_the_impact_does_not_depend_on_rounding():
    """The JVP of a library curve at tau = 0, -0 and a rounded -1e-8 equals the analytic d/dtau (jnp.clip gives
    1/2 and 0 there: the desired outputs' velocity at an impact step then depended on XLA's rounding)."""
    import jax
    import jax.numpy as jnp

    from hzd_jax.gaitlib.library import load_library

    lib = load_library(_lib_file())
    g, _ = lib.interpolate(jnp.float32(0.5), jnp.float32(0.0))
    _, d_ref, _ = g.curve("alpha", False, jnp.float32(0.0))
    f = jax.jit(lambda t: jax.jvp(lambda x: g.curve("alpha", False, x)[0], (t,), (jnp.ones_like(t),))[1])
    for t in (0.0, -0.0, -1e-8, 1e-8):
        assert np.allclose(f(jnp.float32(t)), d_ref, rtol=1e-5, atol=1e-6)
    assert np.allclose(f(jnp.float32(1.5)), 0.0)  # constant beyond the step's end


def test_capture_index():
    from hzd_jax.lab.certify import CertifyError, capture_index

    assert capture_index(20.0) == 46  # impacts 46..48 of at least 49 in 20 s
    assert capture_index(2.0) == 2
    assert capture_index(2.0) % 2 == 0
    with pytest.raises(CertifyError, match="too short"):
        capture_index(1.0)


# ----------------------------------------------------------------------------- file format and info
_LIB = {}


def _lib_file():
    import tempfile

    if "p" not in _LIB:
        _LIB["p"] = _library(Path(tempfile.mkdtemp()), ("gait_vx+0.50_vy+0.00.npz",))
    return _LIB["p"]


def _library(tmp_path, names=("gait_vx+0.00_vy+0.00.npz", "gait_vx+0.50_vy+0.00.npz")):
    from hzd_jax.gaitlib.record import GaitRecord, save_library

    recs = [GaitRecord.load(SINGLE / n) for n in names]
    vx = [r.vx for r in recs]
    return save_library(tmp_path / "lib.npz", vx, [0.0], {(k, 0): r for k, r in enumerate(recs)},
                        {"model_hash": recs[0].meta.get("model_hash")})


def test_library_without_certificates_loads_and_reports_none(tmp_path):
    from hzd_jax.gaitlib.library import load_library
    from hzd_jax.gaitlib.summary import format_summary, library_file_summary

    p = _library(tmp_path)
    load_library(p)
    s = library_file_summary(p)
    assert set(s["certificates"]) == {"stat_dynamics_residual_mujoco"}  # the build's own, from the gait files
    assert s["smoothness"]["outliers"] == []
    assert "closed loop" not in format_summary(s) and "spectral" not in format_summary(s)
    assert [g["vx"] for g in s["gaits"]] == [0.0, 0.5]


def test_certificates_are_stored_kept_and_shown(tmp_path):
    """certify --only nlp on a 2 x 1 library; then closed-loop/stability arrays written as certify writes them
    are read back by info (table and JSON), the controller's loader and the plots."""
    from hzd_jax.gaitlib.library import load_library
    from hzd_jax.gaitlib.record import atomic_savez, load_library_arrays
    from hzd_jax.gaitlib.summary import format_summary, library_file_summary
    from hzd_jax.lab.certify import certify

    p = _library(tmp_path)
    out = tmp_path / "cert.npz"
    r = certify(p, out=out, only=("nlp",))
    assert r["out"] == str(out) and not (tmp_path / f".{out.name}.part").exists()
    arrays, meta = load_library_arrays(out)
    res = arrays["cert_id_residual_coef"]
    # the coefficients at tau = 0 are consistent with MuJoCo's inverse dynamics up to the ddq regression
    assert np.all(np.isfinite(res)) and res.max() < 0.05
    assert list(arrays["cert_nlp_status"].ravel()) == ["", ""]  # single-gait files carry no build record
    assert meta["certificates"]["nlp"]["smoothness_outliers"] == []
    arrays["cert_survived"] = np.array([[1.0], [0.0]])
    arrays["cert_velocity_error"] = np.array([[0.02], [np.nan]])
    arrays["cert_spectral_radius"] = np.array([[0.4], [np.nan]])
    meta["certificates"]["closed_loop"] = {"seconds": 20.0, "velocity_tolerance": 0.05}
    arrays["meta"] = np.array(json.dumps(meta))
    atomic_savez(out, arrays)
    load_library(out)  # the controller's loader ignores certificates
    s = library_file_summary(out)
    c = s["certificates"]
    assert c["closed_loop"] == {"checked": 2, "survived": 1, "walked": 1, "velocity_tolerance": 0.05, "seconds": 20.0,
                                "controller": "preset paper"}  # a file without the controller record: paper
    assert c["stability"]["checked"] == 1 and c["stability"]["max_spectral_radius"] == 0.4
    assert s["gaits"][0]["spectral_radius"] == 0.4 and s["gaits"][1]["velocity_error"] is None
    txt = format_summary(s)
    assert "walked 1/2 within 0.05 m/s" in txt and "spectral radius < 1 for 1/1, max 0.400" in txt
    json.dumps(s, default=float)
    # a later certify of another stage keeps these
    certify(out, only=("nlp",))
    assert load_library_arrays(out)[0]["cert_spectral_radius"][0, 0] == 0.4


def _fake_rollouts(monkeypatch, C, falls=(), calls=None):
    """Replace certify's Runner, closed loop and stability stage by fakes (storage tests): every gait survives
    (but the commands in `falls`) with velocity error 0.3, every orbit gets radius 0.7; `calls` collects the
    commands each stage was given."""
    calls = {} if calls is None else calls

    class FakeRunner:
        def __init__(self, *a, **k):
            self.n_caps = k.get("n_caps", 3)
            self.controller = {"preset": k.get("preset"), "params_file": None}
            self.m = type("M", (), {"nq": 23})()
            self.timing = {"compile_seconds": 0.0, "run_seconds": 0.0}

    def fake_closed_loop(runner, cells, commands, starts, seconds):
        n = len(cells)
        calls.setdefault("closed_loop", []).append([tuple(c) for c in np.asarray(commands).tolist()])
        survived = np.array([tuple(c) not in falls for c in np.asarray(commands).tolist()])
        return {"cells": list(cells), "survived": survived, "velocity_error": np.full(n, 0.3),
                "walks": np.zeros(n, bool), "out_rmse": np.zeros(n), "tau_peak": np.zeros(n),
                "cap_x": np.zeros((n, 3, 45)), "cap_c": np.zeros((n, 3, 6)), "cap_m": np.zeros((n, 3, 10)), "cap_event": np.ones((n, 3), bool),
                "cap_tau": np.zeros((n, 3)), "cap_k": np.full((n, 3), 500)}

    def fake_stability(runner, orbits, eps, dims, width=None):
        calls.setdefault("stability", []).append([tuple(np.asarray(c).tolist()) for _, c in orbits])
        return [{"spectral_radius": 0.7, "valid": True, "leak": 0.1, "restart_residual": 0.001,
                 "fixed_point_residual": 0.01, "spectral_radius_fixed_timing": 0.6, "spectral_radius_plain": 0.65,
                 "dim": 36, "rollouts": 10,
                 "eigenvalues": [[0.7, 0.0]], "guard_events": 1.0, "forced_restart_residual": 0.001} for _ in orbits]

    def fake_decay(runner, items):
        calls.setdefault("decay", []).append([tuple(np.asarray(c).tolist()) for _, c in items])
        calls.setdefault("decay_caps", []).append(runner.n_caps)
        return [{"rate": 0.6, "ok": True, "dev": np.ones((6, 6))} for _ in items]

    monkeypatch.setattr(C, "Runner", FakeRunner)
    monkeypatch.setattr(C, "closed_loop", fake_closed_loop)
    monkeypatch.setattr(C, "stability", fake_stability)
    monkeypatch.setattr(C, "decay_rates", fake_decay)
    return calls


def test_stability_alone_keeps_the_files_closed_loop_certificate(tmp_path, monkeypatch):
    """certify --only stability runs a closed loop for the orbits but leaves the file's closed-loop certificate
    (perhaps another controller's) as it was; the stability arrays are written (rollouts faked here: storage only)."""
    import json

    from hzd_jax.gaitlib.record import atomic_savez, load_library_arrays
    from hzd_jax.lab import certify as C

    p = _library(tmp_path)
    arrays, meta = load_library_arrays(p)
    arrays["cert_survived"] = np.array([[1.0], [1.0]])
    arrays["cert_velocity_error"] = np.array([[0.011], [0.022]])
    meta["certificates"] = {"closed_loop": {"controller": {"preset": "robust_push", "params_file": None}, "walked": 2}}
    atomic_savez(p, {**arrays, "meta": np.array(json.dumps(meta))})

    _fake_rollouts(monkeypatch, C)
    r = C.certify(p, only=("stability",), seconds=2.0)
    assert r["stages"] == ["stability"] and r["orbit_run"]["controller"]["preset"] == "paper"
    arrays, meta = load_library_arrays(p)
    np.testing.assert_array_equal(arrays["cert_velocity_error"], [[0.011], [0.022]])
    assert meta["certificates"]["closed_loop"]["controller"]["preset"] == "robust_push"
    np.testing.assert_array_equal(arrays["cert_spectral_radius"], [[0.7], [0.7]])
    np.testing.assert_array_equal(arrays["cert_stability_valid"], [[1.0], [1.0]])
    assert meta["certificates"]["stability"]["controller"]["preset"] == "paper"
    C.certify(p, only=("closed_loop", "stability"), seconds=2.0)  # asked for: the closed loop is stored
    arrays, meta = load_library_arrays(p)
    np.testing.assert_array_equal(arrays["cert_velocity_error"], [[0.3], [0.3]])
    assert meta["certificates"]["closed_loop"]["controller"]["preset"] == "paper"


def test_missing_certifies_the_rest_and_merges_the_record(tmp_path, monkeypatch):
    """--missing picks only the gaits without the stage's certificate (a fallen gait counts as certified: not
    trusted), merges the run into the file's record (eigenvalues, counts over the file, run list), refuses a run
    with other settings; without --missing other settings clear the other gaits' certificates."""
    from hzd_jax.gaitlib.record import load_library_arrays
    from hzd_jax.lab import certify as C

    p = _library(tmp_path)
    calls = _fake_rollouts(monkeypatch, C, falls={(0.5, 0.0)})
    C.certify(p, only=("stability",), seconds=2.0, gaits=1)
    arrays, meta = load_library_arrays(p)
    np.testing.assert_array_equal(arrays["cert_stability_valid"], [[1.0], [np.nan]])
    r = C.certify(p, only=("stability",), seconds=2.0, missing=True)
    assert r["gaits"] == 1 and calls["closed_loop"] == [[(0.0, 0.0)], [(0.5, 0.0)]]
    assert calls["stability"] == [[(0.0, 0.0)]]  # the second gait fell: no orbit
    arrays, meta = load_library_arrays(p)
    np.testing.assert_array_equal(arrays["cert_stability_valid"], [[1.0], [0.0]])
    np.testing.assert_array_equal(arrays["cert_spectral_radius"], [[0.7], [np.nan]])
    st = meta["certificates"]["stability"]
    assert st["count"] == 2 and st["stable"] == 1 and st["valid"] == 1 and len(st["runs"]) == 2
    assert list(st["eigenvalues"]) == ["+0.00,+0.00"]
    assert C.certify(p, only=("stability",), seconds=2.0, missing=True)["gaits"] == 0  # nothing left
    assert len(calls["closed_loop"]) == 2
    C.certify(p, only=("stability",), seconds=3.0, gaits=1)  # other settings: the other gait's are cleared
    arrays, meta = load_library_arrays(p)
    np.testing.assert_array_equal(arrays["cert_stability_valid"], [[1.0], [np.nan]])
    assert meta["certificates"]["stability"]["count"] == 1 and len(meta["certificates"]["stability"]["runs"]) == 1
    with pytest.raises(C.CertifyError, match="other settings.*orbit_seconds"):
        C.certify(p, only=("stability",), seconds=2.0, missing=True)


def test_decay_stage_stores_the_oracle_per_gait(tmp_path, monkeypatch):
    """certify --only decay: the orbits' closed loop, then the decay oracle of every gait that survived in one call
    (a runner recording 2 x DECAY_STRIDES + 1 sections); a fallen gait gets cert_decay_valid 0 and no rate; the
    record's counts and `hzd gaits info` show it; --missing then finds nothing left."""
    from hzd_jax.gaitlib.record import load_library_arrays
    from hzd_jax.gaitlib.summary import format_summary, library_file_summary
    from hzd_jax.lab import certify as C

    p = _library(tmp_path)
    calls = _fake_rollouts(monkeypatch, C, falls={(0.5, 0.0)})
    r = C.certify(p, only=("decay",), seconds=2.0)
    assert r["stages"] == ["decay"] and calls["decay"] == [[(0.0, 0.0)]]
    assert calls["decay_caps"] == [2 * C.DECAY_STRIDES + 1] and "stability" not in calls
    arrays, meta = load_library_arrays(p)
    np.testing.assert_array_equal(arrays["cert_decay_rate"], [[0.6], [np.nan]])
    np.testing.assert_array_equal(arrays["cert_decay_valid"], [[1.0], [0.0]])
    d = meta["certificates"]["decay"]
    assert (d["count"], d["valid"], d["decaying"], d["max_decay_rate"], d["worst"]) == (2, 1, 1, 0.6, [0.0, 0.0])
    assert d["scale"] == C.DECAY_SCALE and d["controller"]["preset"] == "paper" and "cert_survived" not in arrays
    s = library_file_summary(p)
    assert s["certificates"]["decay"]["decaying"] == 1 and s["gaits"][0]["decay_rate"] == 0.6
    assert "decay (rate < 1 per stride) on 1/2 (1 followed to the end), max rate 0.600" in format_summary(s)
    assert C.certify(p, only=("decay",), seconds=2.0, missing=True)["gaits"] == 0


def test_certify_rejects_bad_options(tmp_path):
    from hzd_jax.lab.certify import CertifyError, certify

    with pytest.raises(CertifyError, match="--only"):
        certify(tmp_path / "missing.npz", only=("nlp", "walk"))
    with pytest.raises(CertifyError, match="--gaits"):
        certify(_library(tmp_path), only=("nlp",), gaits=0)


def test_certify_walks_the_named_controller(tmp_path):
    """The closed loop runs the preset with the parameter file on top (as hzd walk does); a bad name is one error
    naming the option."""
    from hzd_jax.control.controller import PRESETS
    from hzd_jax.errors import ConfigError
    from hzd_jax.lab.certify import Runner, certify

    p = _lib_file()
    assert float(Runner(str(p)).spec.params.step_rate_gain) == 0.0
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"params": {"controller.fp_model[y]": 0.5}}))
    r = Runner(str(p), preset="robust_push", params_file=str(f))
    assert float(r.spec.params.step_rate_gain) == PRESETS["robust_push"]["controller.step_rate_gain"] == 1.5
    assert np.asarray(r.spec.params.fp_model).tolist() == [0.0, 0.5]
    assert float(r.params([0.5, 0.0]).inner.step_rate_gain) == 1.5
    with pytest.raises(ConfigError, match="--preset: unknown preset 'nope'"):
        certify(p, only=("closed_loop",), preset="nope")


# ----------------------------------------------------------------------------- rollouts (slow)
@pytest.mark.slow
def test_section_controller_matches_summarize(tmp_path):
    """MuJoCo C, one gait, 4 s: the in-run step-averaged velocity error equals hzd_jax.sim.metrics.summarize's
    on the recorded run, and the section states are recorded at the controller's impacts."""
    from hzd_jax.interface import CONTROL_DT
    from hzd_jax.lab.certify import SECTION_STEPS, Runner, capture_index
    from hzd_jax.sim import engine as eng
    from hzd_jax.sim.metrics import summarize

    p = _library(tmp_path, ("gait_vx+0.50_vy+0.00.npz",))
    r = Runner(str(p), "mujoco")
    seconds = 4.0
    q0, qd0 = r.spec.initial_state(np.array([0.5, 0.0]))
    setup = eng.make_setup(r.m, r.ids, seconds, 1.0 / CONTROL_DT, record_extra=True)
    n_cap = capture_index(seconds)
    robot = eng.robot_inputs(r.params([0.5, 0.0], n_cap=n_cap), [0.5, 0.0], r.mass)
    met, traj = eng.rollout_mujoco(r.m, setup, r.ctl, robot, q0, qd0)
    assert bool(met.alive)
    s = summarize(traj, CONTROL_DT, seconds)
    ex = {k: np.asarray(v)[-1] for k, v in traj.extra.items()}
    assert s["n_steps_judged"] == int(ex["n_judged"]) > 0
    assert abs(s["velocity_error"] - float(ex["verr_max"])) < 2e-3
    # the section states are SECTION_STEPS control steps after the impacts n_cap, n_cap + 1, n_cap + 2
    imp = np.nonzero(np.asarray(traj.impact))[0]
    assert list(ex["cap_k"]) == [int(imp[n_cap - 1 + i]) + SECTION_STEPS for i in range(3)]


@pytest.mark.slow
def test_certify_closed_loop_and_off_grid_mjx(tmp_path):
    """MJX (the batched engine), one gait: 4 s closed loop at its own speed, and 2 off-grid commands x 2 s."""
    from hzd_jax.gaitlib.record import load_library_arrays
    from hzd_jax.lab.certify import certify

    p = _library(tmp_path, ("gait_vx+0.50_vy+0.00.npz",))
    certify(p, only=("closed_loop",), seconds=4.0, chunk=256)
    arrays, meta = load_library_arrays(p)
    assert arrays["cert_survived"][0, 0] == 1.0 and arrays["cert_velocity_error"][0, 0] < 0.05
    assert arrays["cert_output_rms"][0, 0] < 0.05 and 10 < arrays["cert_tau_peak"][0, 0] < 500
    certify(p, only=(), seconds=2.0, off_grid=2, chunk=256)
    c = load_library_arrays(p)[1]["certificates"]
    assert c["off_grid"]["commands"] == 2 and c["off_grid"]["survived"] == 2
    assert c["closed_loop"]["walked"] == 1  # kept from the first call


#: a random perturbation of the plain closed loop decays no slower than the spectral radius allows, up to this
DECAY_TOLERANCE = 0.05
#: |MJX - MuJoCo C| spectral radius (float32 physics and another contact solver; measured 0.035 on (0.5, 0))
MJX_TOLERANCE = 0.1

@pytest.mark.slow
def test_restart_from_a_section_state_reproduces_the_next_one(tmp_path):
    """MuJoCo C, (0.5, 0): the closed loop restarted (unforced) from a recorded left / right section state
    reaches the recorded next section state: same control step, state and controller memory within float32
    recording (the section is on the control grid and carries the controller's memory)."""
    from hzd_jax.lab.certify import SECTION_STEPS, Runner, closed_loop, sections_of
    from hzd_jax.lab.poincare import Chart

    p = _library(tmp_path, ("gait_vx+0.50_vy+0.00.npz",))
    r = Runner(str(p), "mujoco")
    cmd = np.array([0.5, 0.0])
    cl = closed_loop(r, [(0, 0)], cmd[None], [r.spec.initial_state(cmd)], 4.0)
    secs = sections_of(cl)[0]
    assert all(s["event"] for s in secs) and all(s["k"] - SECTION_STEPS > 0 for s in secs)
    params, starts = [], []
    for i, side in enumerate(("left", "right")):
        c = secs[i]["c"]
        params.append(r.params(cmd, stance_right=side == "right", v_last=c[:2], v_mean=c[2:4], v_int=c[4:],
                               n_start=SECTION_STEPS, n_cap=1))
        starts.append((secs[i]["q"], secs[i]["qd"]))
    cols, ex = r.run(0.5, starts, params, [cmd, cmd])
    for i, side in enumerate(("left", "right")):
        z = secs[i + 1]
        assert ex["cap_k"][i, 0] == z["k"] - secs[i]["k"]  # the next impact at the same control step
        ch = Chart.at(r.m, "right" if side == "left" else "left", z["q"], z["qd"], z["c"])
        a, _ = ch.coords(ex["cap_x"][i, 0, :23], ex["cap_x"][i, 0, 23:], ex["cap_c"][i, 0])
        assert np.linalg.norm(a) < 1e-3, (side, np.linalg.norm(a))


@pytest.mark.slow
def test_restart_restores_the_adaptation_memory(tmp_path):
    """MuJoCo C, (0.5, 0), robust_push (its feedforward scale adapts): the section records the adaptation memory and
    a restart from a left section state with it reaches the recorded next section state (state and memory, within
    float32 recording: measured 2e-4 and 6e-5);
    restarted with a fresh controller's memory it does not (the memory is part of the state)."""
    from hzd_jax.lab.certify import FRESH_MEMORY, SECTION_STEPS, Runner, closed_loop, sections_of
    from hzd_jax.lab.poincare import Chart

    p = _library(tmp_path, ("gait_vx+0.50_vy+0.00.npz",))
    r = Runner(str(p), "mujoco", preset="robust_push")
    cmd = np.array([0.5, 0.0])
    cl = closed_loop(r, [(0, 0)], cmd[None], [r.spec.initial_state(cmd)], 4.0)
    z0, z1 = sections_of(cl)[0][:2]
    assert abs(z0["m"][0] - 1.0) > 1e-3  # the estimate moved off a fresh controller's 1
    c = z0["c"]
    params = [r.params(cmd, v_last=c[:2], v_mean=c[2:4], v_int=c[4:], n_start=SECTION_STEPS, n_cap=1, memory=m)
              for m in (z0["m"], FRESH_MEMORY)]
    cols, ex = r.run(0.5, [(z0["q"], z0["qd"])] * 2, params, [cmd, cmd])
    ch = Chart.at(r.m, "right", z1["q"], z1["qd"], z1["c"])
    res = [np.linalg.norm(ch.coords(ex["cap_x"][i, 0, :23], ex["cap_x"][i, 0, 23:], ex["cap_c"][i, 0])[0]) for i in (0, 1)]
    assert res[0] < 1e-3 and np.abs(ex["cap_m"][0, 0] - z1["m"]).max() < 5e-4, (res, ex["cap_m"][0, 0], z1["m"])
    assert res[1] > 10 * res[0], res


@pytest.mark.slow
def test_stride_map_of_a_walking_gait_is_stable(tmp_path):
    """MJX, one gait that walks: the stride map's spectral radius < 1, its restart reproduces the orbit (within the
    certificate's RESTART_MAX: float32 recording), and a perturbation of a plain closed loop decays at the rate the
    spectral radius says (the oracle)."""
    from hzd_jax.gaitlib.record import load_library_arrays
    from hzd_jax.lab.certify import RESTART_MAX, Runner, certify, closed_loop, perturbation_decay, sections_of

    p = _library(tmp_path, ("gait_vx+0.50_vy+0.00.npz",))
    certify(p, only=("closed_loop", "stability"), seconds=4.0, chunk=256)
    arrays, meta = load_library_arrays(p)
    # per step: unforced restart, nominal + 2 x 36 forced at M, 2 forced at M -/+ 1, 2 x 36 unforced (crossing times)
    assert meta["certificates"]["stability"]["runs"][-1]["stability_rollouts"] == 2 * (1 + 1 + 2 * 36 + 2 + 2 * 36)
    assert np.isfinite(arrays["cert_spectral_radius_fixed_timing"][0, 0]) and np.isfinite(arrays["cert_spectral_radius_plain"][0, 0])
    assert arrays["cert_restart_residual"][0, 0] < RESTART_MAX and arrays["cert_poincare_leak"][0, 0] < 0.25
    rho = arrays["cert_spectral_radius"][0, 0]
    assert 0.0 < rho < 1.0
    r = Runner(str(p), "mjx", chunk=256, n_caps=13)
    cmd = np.array([0.5, 0.0])
    cl = closed_loop(Runner(str(p), "mjx", chunk=256), [(0, 0)], cmd[None], [r.spec.initial_state(cmd)], 4.0)
    d = perturbation_decay(r, sections_of(cl)[0][0], cmd, scale=0.02, n_dirs=4)
    assert d["ok"] and d["rate"] < rho + DECAY_TOLERANCE, (d["rate"], rho)


@pytest.mark.slow
def test_spectral_radius_mjx_against_mujoco_c(tmp_path):
    """The stride map's spectral radius of one gait from MJX against MuJoCo C (independent physics code)."""
    from hzd_jax.lab.certify import certify

    p = _library(tmp_path, ("gait_vx+0.50_vy+0.00.npz",))
    r = certify(p, only=("closed_loop", "stability"), seconds=4.0, check_mujoco=1, chunk=256)
    (chk,) = r["certificates"]["stability"]["mujoco_check"]
    assert chk["mujoco"] is not None and chk["mujoco"] < 1.0
    assert abs(chk["mujoco"] - chk["mjx"]) < MJX_TOLERANCE


#: |stride-map spectral radius - the plain closed loop's per-stride decay| on a gait off (0.5, 0) (measured on
#: (-0.2, 0.2), 6 s: 0.671 against 0.630 / 0.736 at perturbation sizes 0.02 / 0.005; the old timing term gave 5.9)
ORACLE_TOLERANCE = 0.15


@pytest.mark.slow
def test_stride_map_radius_agrees_with_perturbation_decay_off_the_validated_gait(tmp_path):
    """MJX, the shipped library's (-0.2, 0.2) gait (lateral and backward): the certificate's spectral radius equals
    the decay per stride of random perturbations of the plain closed loop (the oracle) within ORACLE_TOLERANCE,
    and its linearization is flagged valid."""
    import shutil

    from hzd_jax.gaitlib.record import load_library_arrays
    from hzd_jax.lab.certify import Runner, _start, closed_loop, perturbation_decay, sections_of, stability, trusted

    p = tmp_path / "lib.npz"
    shutil.copy(ROOT / "gaits" / "cassie_library.npz", p)
    arrays, _ = load_library_arrays(p)
    cell = (int(np.argmin(np.abs(arrays["vx_axis"] + 0.2))), int(np.argmin(np.abs(arrays["vy_axis"] - 0.2))))
    cmd = np.array([-0.2, 0.2])
    r = Runner(str(p), "mjx", chunk=512)
    cl = closed_loop(r, [cell], cmd[None], [_start(arrays, *cell, r.m.nq)], 6.0)
    assert cl["survived"][0]
    secs = sections_of(cl)[0]
    (s,) = stability(r, [(secs, cmd)])
    assert trusted(s), s
    d = perturbation_decay(Runner(str(p), "mjx", chunk=512, n_caps=13), secs[0], cmd, scale=0.02, n_dirs=4)
    assert d["ok"] and abs(s["spectral_radius"] - d["rate"]) < ORACLE_TOLERANCE, (s["spectral_radius"], d["rate"])
