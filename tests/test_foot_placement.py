"""Reduced-model foot placement (Params.fp_model): the linear inverted pendulum's closed form against a
numeric integration of its ODE, the deadbeat property of the correction in the same linear model (checked
by integrating through the touch-down and the next step), the bounds, and that with the option off the
controller step is the paper's (every output bit for bit, whatever the option's other parameters).

The gait library here is random coefficient arrays (test input, as in test_control.py), not gaits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hzd_jax.control.controller import G, Params, WalkingController, lip_predict, reduced_model_offset
from hzd_jax.control.nominal import NominalModel

from .conftest import random_states
from .test_control import _obs, _test_library


def _rk4(x, v, t, omega, n=4000):
    """x'' = omega^2 x by classical Runge-Kutta (the oracle)."""
    h = t / n
    f = lambda s: np.array([s[1], omega ** 2 * s[0]])  # noqa: E731
    s = np.array([x, v], float)
    for _ in range(n):
        k1 = f(s); k2 = f(s + h / 2 * k1); k3 = f(s + h / 2 * k2); k4 = f(s + h * k3)  # noqa: E702
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_lip_closed_form_matches_integration():
    with jax.enable_x64(True):
        for x, v, t, z0 in ((0.03, 0.4, 0.3, 1.0), (-0.1, -0.2, 0.4, 0.8), (0.0, 0.57, 0.05, 1.05)):
            om = np.sqrt(G / z0)
            xt, vt = lip_predict(jnp.float64(x), jnp.float64(v), jnp.float64(t), om)
            np.testing.assert_allclose([float(xt), float(vt)], _rk4(x, v, t, om), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("gain", [1.0, 0.5, 0.0])
def test_correction_sets_end_of_next_step_velocity(gain):
    """Deviations from a nominal step in the LIP: integrate the current step to touch-down, move the next
    foot by Delta relative to the pelvis (the next step starts at deviation -Delta in position, dv_T in
    velocity), integrate the next step (T): its end velocity deviation is dv_T + gain (dv_cmd - dv_T);
    gain 1 (deadbeat) puts it at the commanded change dv_cmd."""
    T, z0 = 0.4, 0.95
    om = np.sqrt(G / z0)
    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        for _ in range(5):
            dx, dv, dcmd = rng.normal(0, 0.05), rng.normal(0, 0.4), rng.normal(0, 0.2)
            t_left = rng.uniform(0.0, T)
            delta = float(reduced_model_offset(jnp.float64(dx), jnp.float64(dv), jnp.float64(dcmd),
                                               jnp.float64(t_left), T, jnp.float64(z0), jnp.float64(gain)))
            _, dv_T = _rk4(dx, dv, t_left, om)
            _, dv_end = _rk4(-delta, dv_T, T, om)
            np.testing.assert_allclose(dv_end, dv_T + gain * (dcmd - dv_T), atol=1e-9)
    # without a deviation and without a commanded change the gait's own placement is kept
    z = jnp.zeros(2)
    assert np.all(np.asarray(reduced_model_offset(z, z, z, 0.2, T, 1.0, jnp.ones(2))) == 0.0)


@pytest.fixture(scope="module")
def setup(mj_model):
    nominal = NominalModel.from_mjmodel(mj_model)
    with jax.enable_x64(True):
        sy = np.asarray(jax.jit(nominal.kinematics)(jnp.asarray(mj_model.key("stand").qpos), False).y)
    ctl = WalkingController(nominal, 0.4)
    return nominal, ctl, _test_library(sy), jax.jit(ctl.step)


def _states(mj_model):
    return random_states(mj_model, 3, seed=5, spread=0.1)


def test_option_off_is_the_paper_controller(mj_model, setup):
    """fp_model 0: every output of the step equals the paper controller's bit for bit, whatever the option's
    other parameters; the offset is the paper's Delta = clip(K~p (v~ - v^d) + K~d (v~ - v_bar))."""
    nominal, ctl, lib, step = setup
    f = jnp.float32
    paper = Params.default(nominal, command=(0.3, -0.1))
    other = paper.replace(fp_model_gain=jnp.asarray([0.3, 2.0], f), fp_model_height=jnp.asarray(0.7, f),
                          fp_inward_limit=jnp.asarray(0.5, f))
    for k, (q, v) in enumerate(_states(mj_model)):
        for sr in (False, True):
            cs = ctl.init(paper, _obs(q, v, 0.0), stance_right=sr, v_last=(0.2, 0.05))
            out_a = step(paper, cs, _obs(q, v, 0.1 + 0.05 * k), lib)
            out_b = step(other, cs, _obs(q, v, 0.1 + 0.05 * k), lib)
            for a, b in zip(jax.tree_util.tree_leaves(out_a), jax.tree_util.tree_leaves(out_b)):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
            info = out_a[2]
            vt, vl, vd = (np.asarray(x, np.float32) for x in (info.v_tilde, info.v_last, paper.command))
            ref = np.clip(np.float32(0.1) * (vt - vd) + np.asarray(paper.fp_kd) * (vt - vl), -0.3, 0.3)
            np.testing.assert_allclose(np.asarray(info.delta), ref, rtol=1e-6, atol=1e-7)


def test_bounds_hold(mj_model, setup):
    """With the reduced model on and a large velocity error (a push), |Delta| <= fp_limit per axis and the
    swing foot never moves inward by more than fp_inward_limit (swing foot at -y for a left stance)."""
    nominal, ctl, lib, step = setup
    f = jnp.float32
    base = Params.default(nominal).replace(fp_model=jnp.ones(2, f), fp_limit=jnp.asarray([0.25, 0.2], f),
                                           fp_inward_limit=jnp.asarray(0.03, f))
    hit_limit = hit_inward = 0
    for q, v in _states(mj_model):
        for sr in (False, True):
            for push in ((2.0, 0.0), (0.0, 2.0), (0.0, -2.0), (-1.5, 1.5), (0.1, 0.1)):
                v2 = np.array(v, float)
                v2[:2] += push
                cs = ctl.init(base, _obs(q, v2, 0.0), stance_right=sr)
                _, _, info = step(base, cs, _obs(q, v2, 0.2), lib)
                d = np.asarray(info.delta)
                assert np.all(np.abs(d) <= np.array([0.25, 0.2]) + 1e-7), d
                side = 1.0 if sr else -1.0
                assert side * d[1] >= -0.03 - 1e-7, (sr, d)
                hit_limit += int(np.any(np.isclose(np.abs(d), [0.25, 0.2])))
                hit_inward += int(np.isclose(side * d[1], -0.03))
    assert hit_limit > 0 and hit_inward > 0  # both bounds were active somewhere (the test can fail)


def test_speed_ramp_blends_between_the_paper_regulator_and_the_full_weight(mj_model, setup):
    """fp_model_speed (v_lo, v_hi): below v_lo the step is fp_model 0's bit for bit, above v_hi the unramped
    blend's, in between Delta is the blend with w scaled by (|v^d_x| - v_lo) / (v_hi - v_lo) (Delta is linear in w)."""
    nominal, ctl, lib, step = setup
    f = jnp.float32
    ramp = jnp.asarray([0.6, 1.0], f)
    for vx, frac in ((0.3, 0.0), (-0.5, 0.0), (1.1, 1.0), (-1.0, 1.0), (0.7, 0.25), (-0.9, 0.75)):
        paper = Params.default(nominal, command=(vx, 0.1)).replace(  # no bound active: Delta linear in w
            fp_limit=jnp.asarray([10.0, 10.0], f), fp_inward_limit=jnp.asarray(10.0, f))
        full = paper.replace(fp_model=jnp.asarray([0.0, 0.5], f))
        ramped = full.replace(fp_model_speed=ramp)
        q, v = _states(mj_model)[0]
        cs = ctl.init(paper, _obs(q, v, 0.0), v_last=(vx - 0.1, 0.05))
        outs = [step(p, cs, _obs(q, v, 0.12), lib) for p in (paper, full, ramped)]
        d0, d1, dr = (np.asarray(o[2].delta, float) for o in outs)
        assert abs(d1[1] - d0[1]) > 1e-3  # the blend moves the foot here (the test can fail)
        if frac in (0.0, 1.0):
            for a, b in zip(jax.tree_util.tree_leaves(outs[2]), jax.tree_util.tree_leaves(outs[0 if frac == 0 else 1])):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        else:
            np.testing.assert_allclose(dr, d0 + frac * (d1 - d0), atol=2e-6)


def test_foot_placement_integral(mj_model, setup):
    """fp_ki: 0 leaves the step bit for bit; otherwise Delta moves by fp_ki times the step's new leaky velocity
    integral v_int = acc_decay v_int_0 + dt (v~ - v^d) (no bound active), on each axis separately, bounded by
    fp_int_limit."""
    nominal, ctl, lib, step = setup
    f = jnp.float32
    base = Params.default(nominal, command=(0.4, 0.2)).replace(
        fp_limit=jnp.asarray([10.0, 10.0], f), fp_inward_limit=jnp.asarray(10.0, f))
    ki = base.replace(fp_ki=jnp.asarray([0.3, 0.7], f))
    for k, (q, v) in enumerate(_states(mj_model)):
        cs = ctl.init(base, _obs(q, v, 0.0), stance_right=bool(k % 2), v_last=(0.3, 0.1))
        cs = cs.replace(v_int=jnp.asarray([0.05, -0.08], f))
        obs = _obs(q, v, 0.1 + 0.05 * k)
        out0, out1 = step(base, cs, obs, lib), step(ki, cs, obs, lib)
        outz = step(ki.replace(fp_ki=jnp.zeros(2, f)), cs, obs, lib)
        for a, b in zip(jax.tree_util.tree_leaves(out0), jax.tree_util.tree_leaves(outz)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        info0, info1 = out0[2], out1[2]
        vt, vd = np.asarray(info0.v_tilde, float), np.asarray(base.command, float)
        v_int = np.float64(base.acc_decay) * np.array([0.05, -0.08]) + ctl.control_dt * (vt - vd)
        np.testing.assert_allclose(np.asarray(out1[1].v_int, float), v_int, atol=1e-6)
        d0, d1 = np.asarray(info0.delta, float), np.asarray(info1.delta, float)
        assert np.all(np.abs(d1 - d0) > 1e-3)  # the integral moves the foot here (the test can fail)
        np.testing.assert_allclose(d1 - d0, [0.3, 0.7] * v_int, atol=2e-6)
        lim = np.array([0.5, 0.25]) * np.abs([0.3, 0.7] * v_int)  # anti-windup: the integral's share bounded
        d2 = np.asarray(step(ki.replace(fp_int_limit=jnp.asarray(lim, f)), cs, obs, lib)[2].delta, float)
        np.testing.assert_allclose(d2 - d0, np.clip([0.3, 0.7] * v_int, -lim, lim), atol=2e-6)
