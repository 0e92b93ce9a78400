"""The walking controller's step: desired outputs and their derivatives, the foot-placement map,
the step machine with synthetic impacts, batching over robots and compile-once.

The coefficient arrays below are arbitrary test inputs (random Bézier coefficients
around the standing outputs) used to check the controller's math; they are not
gaits and nothing here claims walking.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hzd_jax.control.controller import Obs, Params, WalkingController, foot_placement, step_rate_error
from hzd_jax.control.nominal import NominalModel
from hzd_jax.gaitlib.library import GaitLibrary
from hzd_jax.gaitlib.record import COEF_SHAPES
from hzd_jax.model import spec

from .conftest import random_states


@pytest.fixture(scope="module")
def nominal(mj_model):
    return NominalModel.from_mjmodel(mj_model)


@pytest.fixture(scope="module")
def stand_y(nominal, mj_model):
    with jax.enable_x64(True):
        return np.asarray(jax.jit(nominal.kinematics)(jnp.asarray(mj_model.key("stand").qpos), False).y)


def _test_library(stand_y, seed=0, dtype=jnp.float32):
    """A 2 x 2 grid of random coefficient arrays (test input only): N(0, 0.01^2) plus the standing outputs."""
    rng = np.random.default_rng(seed)
    coefs = {k: rng.normal(0, 0.01, (2, 2) + s) for k, s in COEF_SHAPES.items()}
    coefs["alpha"] = coefs["alpha"] + stand_y[None, None, None, :, None]
    return GaitLibrary({k: jnp.asarray(v, dtype) for k, v in coefs.items()}, (0.0, 0.5), (-0.2, 0.2), 0.4)


@pytest.fixture(scope="module")
def setup(nominal, stand_y):
    ctl = WalkingController(nominal, 0.4)
    lib = _test_library(stand_y)
    step = jax.jit(ctl.step)
    return ctl, lib, step


def _obs(q, v, t, dtype=jnp.float32):
    return Obs(jnp.asarray(q, dtype), jnp.asarray(v, dtype), jnp.asarray(t, dtype), jnp.zeros(2, dtype))


def test_foot_placement_map(stand_y):
    """Delta = 0 leaves y^d unchanged; otherwise the nominal foot offset moves by exactly Delta."""
    yd = jnp.asarray(stand_y) + jnp.asarray(np.random.default_rng(1).normal(0, 0.05, 9))
    with jax.enable_x64(True):
        yd = yd.astype(jnp.float64)
        np.testing.assert_allclose(np.asarray(foot_placement(yd, jnp.zeros(2))), np.asarray(yd), atol=1e-12)
        delta = jnp.asarray([0.07, -0.04])
        y2 = foot_placement(yd, delta)

        def foot(y):
            L, lp, lr, roll, pitch = y[4], y[5], y[6], y[0], y[1]
            px, py = -L * jnp.sin(lp + pitch), L * jnp.sin(lr + roll)
            return jnp.stack([px, py, jnp.sqrt(L * L - px * px - py * py)])

        np.testing.assert_allclose(np.asarray(foot(y2) - foot(yd)), [0.07, -0.04, 0.0], atol=1e-12)
        np.testing.assert_allclose(np.asarray(y2)[[0, 1, 2, 3, 7, 8]], np.asarray(yd)[[0, 1, 2, 3, 7, 8]])


def test_desired_output_derivative_by_finite_differences(nominal, stand_y):
    """dy^d/dtau (Bezier + blended foot placement) vs central differences, float64."""
    ctl = WalkingController(nominal, 0.4)
    with jax.enable_x64(True):
        lib = _test_library(stand_y, seed=2, dtype=jnp.float64)
        gait, _ = lib.interpolate(jnp.asarray(0.2), jnp.asarray(0.05))
        delta = jnp.asarray([0.05, 0.03])
        f = jax.jit(lambda tau, sr: ctl.desired_outputs(gait, sr, tau, delta))
        for sr in (False, True):
            for tau in (0.1, 0.45, 0.9):
                yd, dyd = f(jnp.asarray(tau), sr)
                h = 1e-6
                fd = (f(jnp.asarray(tau + h), sr)[0] - f(jnp.asarray(tau - h), sr)[0]) / (2 * h)
                np.testing.assert_allclose(np.asarray(dyd), np.asarray(fd), atol=1e-7)
        # at tau = 0 the offset is not yet applied: y^d is the library's Bezier value
        a0 = np.asarray(gait.alpha)[1, :, 0]
        np.testing.assert_allclose(np.asarray(f(jnp.asarray(0.0), True)[0]), a0, atol=1e-12)


def test_output_error_and_rate(mj_model, nominal, setup):
    """Info.y = y^a(q) - y^d and Info.dy = Jy qd - dy^d/dt, with Jy checked by a finite difference of y^a."""
    ctl, lib, step = setup
    params = Params.default(nominal)
    q, v = random_states(mj_model, 1, seed=8, spread=0.1)[0]
    v = 0.3 * v
    cs = ctl.init(params, _obs(q, v, 0.0))
    _, _, info = step(params, cs, _obs(q, v, 0.12), lib)
    import mujoco

    h = 1e-3
    qp, qm = q.copy(), q.copy()
    mujoco.mj_integratePos(mj_model, qp, v, h)
    mujoco.mj_integratePos(mj_model, qm, v, -h)
    kin = jax.jit(nominal.kinematics)
    dya_fd = (np.asarray(kin(jnp.asarray(qp, jnp.float32), False).y) - np.asarray(kin(jnp.asarray(qm, jnp.float32), False).y)) / (2 * h)
    _, dyd = ctl.desired_outputs(lib.interpolate(0.0, 0.0)[0], False, jnp.asarray(0.12 / 0.4), info.delta)
    np.testing.assert_allclose(np.asarray(info.dy), dya_fd - np.asarray(dyd) / 0.4, atol=2e-2 * (1 + np.abs(dya_fd).max()))
    np.testing.assert_allclose(np.asarray(info.y), np.asarray(info.ya) - np.asarray(info.yd), atol=1e-6)


def test_step_machine_synthetic_impacts(mj_model, nominal, setup):
    """At the standing pose both soles are on the ground: no impact before mid-step, an impact
    after it; with touch-down detection disabled the time fallback ends the step at tau_max."""
    ctl, lib, step = setup
    q = mj_model.key("stand").qpos
    v = np.zeros(mj_model.nv)
    v[:2] = (0.3, -0.2)  # pelvis velocity [m/s]: the averaged quantity
    params = Params.default(nominal)
    cs = ctl.init(params, _obs(q, v, 0.0))
    # tau = 0.25 < impact_tau_min: no impact, the step's velocity samples accumulate
    _, cs1, info1 = step(params, cs, _obs(q, v, 0.1), lib)
    assert not bool(info1.impact) and not bool(cs1.stance_right)
    _, cs2, info2 = step(params, cs1, _obs(q, v, 0.101), lib)
    # tau = 0.6: the swing sole is at the stance sole's height -> impact, legs swap
    _, cs3, info3 = step(params, cs2, _obs(q, v, 0.24), lib)
    assert bool(info3.impact) and bool(cs3.stance_right) and int(cs3.n_steps) == 1
    assert float(cs3.t_impact) == pytest.approx(0.24)
    # v_bar_{k-1} is the mean pelvis velocity over the finished step
    np.testing.assert_allclose(np.asarray(cs3.v_last), (np.asarray(info1.v_a) + np.asarray(info2.v_a)) / 2, atol=1e-6)
    assert float(info3.tau) == 0.0
    # touch-down detection off (impact height -1 m): only the time fallback at tau >= 1
    p_off = params.replace(impact_height=jnp.asarray(-1.0, jnp.float32))
    _, cs4, info4 = step(p_off, cs3, _obs(q, v, 0.24 + 0.39), lib)
    assert not bool(info4.impact)
    _, cs5, info5 = step(p_off, cs4, _obs(q, v, 0.24 + 0.4), lib)
    assert bool(info5.impact) and not bool(cs5.stance_right) and int(cs5.n_steps) == 2


def test_torque_saturation(mj_model, nominal, setup):
    ctl, lib, step = setup
    q, v = random_states(mj_model, 1, seed=9, spread=0.3)[0]
    params = Params.default(nominal).replace(torque_limit=jnp.full(10, 0.05, jnp.float32),
                                             foot_moment_cap=jnp.asarray(0.0, jnp.float32))
    cs = ctl.init(params, _obs(q, v, 0.0))
    u, _, info = step(params, cs, _obs(q, v, 0.05), lib)
    np.testing.assert_allclose(np.asarray(u), np.clip(np.asarray(info.u), -0.05, 0.05), atol=0)
    assert np.abs(np.asarray(info.u)).max() > 0.05
    # with the foot-moment cap (eq. 4) the stance foot motor stays within (l/2) lambda_z / gear
    params = params.replace(torque_limit=Params.default(nominal).torque_limit, foot_moment_cap=jnp.asarray(1.0, jnp.float32))
    u, _, info = step(params, cs, _obs(q, v, 0.05), lib)
    cap = spec.FOOT_LENGTH / 2 * max(float(info.lam[2]), 0.0) / nominal.gear[ctl.foot_left]
    assert abs(float(u[ctl.foot_left])) <= cap + 1e-6


def test_heel_side_foot_cap(mj_model, nominal, setup):
    """foot_moment_cap_heel c_h: the stance foot motor lies in [-c (l/2) lambda_z, c_h (l/2) lambda_z] / gear
    (toe-up torque is +), and the heel bound binds where the toe-up request exceeds it; c_h 0 (off): the
    symmetric eq. 4 clip, bit for bit."""
    ctl, lib, step = setup
    base = Params.default(nominal)
    c, c_h = float(base.foot_moment_cap), 0.05
    hit = 0
    for q, v in random_states(mj_model, 6, seed=4, spread=0.3):
        cs = ctl.init(base, _obs(q, v, 0.0))
        u0, _, info = step(base, cs, _obs(q, v, 0.05), lib)
        f = ctl.foot_right if bool(info.stance_right) else ctl.foot_left
        unit = spec.FOOT_LENGTH / 2 * max(float(info.lam[2]), 0.0) / nominal.gear[f]
        lim = min(float(base.torque_limit[f]), c * unit)
        assert float(u0[f]) == float(np.clip(np.float32(info.u[f]), -np.float32(lim), np.float32(lim)))
        on = base.replace(foot_moment_cap_heel=jnp.asarray(c_h, jnp.float32))
        u1, _, info1 = step(on, cs, _obs(q, v, 0.05), lib)
        np.testing.assert_array_equal(np.delete(np.asarray(u1), f), np.delete(np.asarray(u0), f))
        assert -c * unit - 1e-6 <= float(u1[f]) <= c_h * unit + 1e-6
        if float(info1.u[f]) > c_h * unit:
            hit += 1
            assert float(u1[f]) == pytest.approx(c_h * unit, rel=1e-5)
        else:
            assert float(u1[f]) == float(u0[f])
    assert hit > 0  # the heel bound bound at least once


def test_step_rate_adaptation(mj_model, nominal, setup):
    """step_rate_gain k: the phase advances at r = 1 + clip(k (|v~ - v^d| - dead), 0, max - 1), i.e. t_impact
    moves back by dt (r - 1) per control step; off (k 0): t_impact and the motor command are the paper's, bit
    for bit."""
    ctl, lib, step = setup
    base = Params.default(nominal, command=(0.3, 0.0))
    (q, v), = random_states(mj_model, 1, seed=5, spread=0.2)
    cs = ctl.init(base, _obs(q, v, 0.0))
    u0, s0, info0 = step(base, cs, _obs(q, v, 0.05), lib)
    assert float(s0.t_impact) == float(cs.t_impact)
    err = float(np.linalg.norm(np.asarray(info0.v_tilde) - np.array([0.3, 0.0])))
    assert err > 0.2  # the random state is off the gait's velocity
    for k, mx in ((0.5, 3.0), (50.0, 1.5)):  # unsaturated; saturated at step_rate_max
        on = base.replace(step_rate_gain=jnp.asarray(k, jnp.float32), step_rate_dead=jnp.asarray(0.1, jnp.float32),
                          step_rate_max=jnp.asarray(mx, jnp.float32))
        u1, s1, info1 = step(on, cs, _obs(q, v, 0.05), lib)
        r = 1.0 + min(k * (err - 0.1), mx - 1.0)
        assert float(cs.t_impact) - float(s1.t_impact) == pytest.approx(ctl.control_dt * (r - 1.0), rel=1e-4)
        np.testing.assert_array_equal(np.asarray(info1.y), np.asarray(info0.y))  # this step's phase is unchanged
        assert np.abs(np.asarray(info1.dy) - np.asarray(info0.dy)).max() > 0  # dy^d/dt scales with r
    # the next step runs at the advanced phase
    _, _, info2 = step(on, s1, _obs(q, v, 0.051), lib)
    assert float(info2.tau) == pytest.approx((0.051 - float(s1.t_impact)) / ctl.step_time, rel=1e-5)


def test_step_rate_error_per_axis(mj_model, nominal, setup):
    """step_rate_error: |(w_x e_x', w_y e_y)| with e_x' = e_x backward (e_x < 0), (1 - b) e_x forward, against
    hand-computed values; the defaults (1, 1), 0 give the 2-norm bit for bit; in the controller the phase rate
    with weight (1, 0) follows the sagittal error of v~ - v^d alone."""
    f = lambda e, w, b: float(step_rate_error(jnp.asarray(e, jnp.float32), jnp.asarray(w, jnp.float32),  # noqa: E731
                                              jnp.asarray(b, jnp.float32)))
    assert f([0.3, 0.4], [1, 1], 0) == pytest.approx(0.5)
    assert f([0.3, 0.4], [1, 0], 0) == pytest.approx(0.3)
    assert f([-0.3, 0.4], [1, 0], 1) == pytest.approx(0.3)   # backward: counted fully
    assert f([0.3, 0.4], [1, 0], 1) == 0.0                   # forward: not counted
    assert f([0.3, 0.4], [1, 1], 0.5) == pytest.approx(np.hypot(0.15, 0.4))
    assert f([-0.2, 0.1], [2, 0.5], 0.5) == pytest.approx(np.hypot(0.4, 0.05))
    rng = np.random.default_rng(0)
    for e in rng.normal(0.0, 0.5, (20, 2)).astype(np.float32):
        ej = jnp.asarray(e)
        assert float(step_rate_error(ej, jnp.ones(2, jnp.float32), jnp.float32(0.0))) == float(jnp.sqrt(jnp.sum(ej ** 2)))
    ctl, lib, step = setup
    base = Params.default(nominal, command=(0.3, 0.0))
    (q, v), = random_states(mj_model, 1, seed=5, spread=0.2)
    cs = ctl.init(base, _obs(q, v, 0.0))
    _, _, info0 = step(base, cs, _obs(q, v, 0.05), lib)
    err = np.asarray(info0.v_tilde) - np.array([0.3, 0.0])
    k = 0.5
    for w, b, e in (((1.0, 0.0), 0.0, abs(err[0])), ((0.0, 1.0), 0.0, abs(err[1])),
                    ((1.0, 1.0), 1.0, np.hypot(min(err[0], 0.0), err[1]))):
        on = base.replace(step_rate_gain=jnp.float32(k), step_rate_dead=jnp.float32(0.0),
                          step_rate_weight=jnp.asarray(w, jnp.float32), step_rate_backward=jnp.float32(b))
        _, s1, _ = step(on, cs, _obs(q, v, 0.05), lib)
        r = 1.0 + min(k * e, 1.0)
        assert float(cs.t_impact) - float(s1.t_impact) == pytest.approx(ctl.control_dt * (r - 1.0), rel=1e-4, abs=1e-9)
    assert min(abs(err[0]), abs(err[1])) > 0.05  # both axes are off, so the three weights give distinct rates


def test_command_rate_limit(mj_model, nominal, setup):
    """command_rate: v^d starts at the first step's command and then moves toward the command by at most
    command_rate * dt per control step (per axis); 0 leaves v^d = command."""
    ctl, lib, step = setup
    q, v = random_states(mj_model, 1, seed=3, spread=0.0)[0]
    f = jnp.float32
    params = Params.default(nominal, command=(0.2, -0.1)).replace(command_rate=jnp.asarray([0.5, 2.0], f))
    cs = ctl.init(params.replace(command=jnp.zeros(2, f)), _obs(q, v, 0.0))
    _, cs, _ = step(params, cs, _obs(q, v, 0.0), lib)
    np.testing.assert_allclose(np.asarray(cs.command), [0.2, -0.1], atol=1e-7)  # starts at the command
    target = params.replace(command=jnp.asarray([1.2, -0.103], f))
    _, cs, _ = step(target, cs, _obs(q, v, 0.001), lib)
    np.testing.assert_allclose(np.asarray(cs.command), [0.2 + 0.5e-3, -0.102], atol=1e-6)
    _, cs, _ = step(target, cs, _obs(q, v, 0.002), lib)
    np.testing.assert_allclose(np.asarray(cs.command), [0.2 + 1e-3, -0.103], atol=1e-6)
    off = target.replace(command_rate=jnp.zeros(2, f))
    _, cs, _ = step(off, cs, _obs(q, v, 0.003), lib)
    np.testing.assert_allclose(np.asarray(cs.command), [1.2, -0.103], atol=1e-7)


@pytest.mark.parametrize("coupling", [1.0, 0.0])
def test_pd_on_nine_motors_with_passive_stance_foot(mj_model, nominal, setup, coupling):
    """Eq. 21 with the stance foot passive: the PD torque (u - u_ff) x gear is zero at the stance foot and
    solves (dy/dq_m) tau = -(Kp y + Kd dy) on the other nine motors; dy/dq_m the stance-manifold Jacobian
    (pd_coupling 1) or its decoupled form (0: pelvis roll / pitch rows on the stance hip roll / pitch, swing
    foot row on the swing foot, the other rows unchanged)."""
    ctl, lib, step = setup
    q, v = random_states(mj_model, 1, seed=10, spread=0.1)[0]
    params = Params.default(nominal).replace(pd_coupling=jnp.asarray(coupling, jnp.float32))
    for sr in (False, True):
        cs = ctl.init(params, _obs(q, v, 0.0), stance_right=sr)
        _, _, info = step(params, cs, _obs(q, v, 0.05), lib)
        tau = (np.asarray(info.u) - np.asarray(info.u_ff)) * nominal.gear
        foot = ctl.foot_right if sr else ctl.foot_left
        keep = ctl.keep_right if sr else ctl.keep_left
        assert tau[foot] == 0.0
        with jax.enable_x64(True):
            kin = jax.jit(nominal.kinematics)(jnp.asarray(q), sr)
            Jm = np.array(ctl.manifold_output_jacobian(kin))
        if coupling == 0.0:  # the decoupled rows, written out from the actuator names
            st, sw = ("right", "left") if sr else ("left", "right")
            for row, name in ((0, f"{st}_hip_roll"), (1, f"{st}_hip_pitch"), (8, f"{sw}_foot")):
                c = spec.ACTUATOR_NAMES.index(name)
                Jm[row, np.arange(10) != c] = 0.0
        e = np.asarray(params.kp) * np.asarray(info.y) + np.asarray(params.kd) * np.asarray(info.dy)
        np.testing.assert_allclose(Jm[:, keep] @ tau[keep], -e, rtol=0, atol=2e-3 * (1 + np.abs(e).max()))


def test_manifold_jacobian_equals_general_solve(mj_model, nominal, setup):
    """dy/dq_m by the structured back-substitution = Jy_m - Jy_o C_o^-1 C_m by a general solve of the 12
    constraints (float64, random states, both stance sides)."""
    ctl = setup[0]
    with jax.enable_x64(True):
        kin_fn = jax.jit(nominal.kinematics)
        for q, _ in random_states(mj_model, 4, seed=21, spread=0.2):
            for sr in (False, True):
                kin = kin_fn(jnp.asarray(q), sr)
                C = np.vstack([np.asarray(kin.Jc[:5]), np.asarray(kin.J_roll), np.asarray(kin.Jc[5:])])
                Jy = np.asarray(kin.Jy)
                ref = Jy[:, ctl.act] - Jy[:, ctl.other] @ np.linalg.solve(C[:, ctl.other], C[:, ctl.act])
                np.testing.assert_allclose(np.asarray(ctl.manifold_output_jacobian(kin)), ref, rtol=0, atol=1e-10)


def _batch(nominal, mj_model, n=8, seed=4):
    """n robots: gains U(0.5, 1.5) x paper, commands U(-0.5, 0.5) m/s, random states."""
    rng = np.random.default_rng(seed)
    base = Params.default(nominal)
    ps = [base.replace(kp=base.kp * jnp.asarray(rng.uniform(0.5, 1.5, 9), jnp.float32),
                       kd=base.kd * jnp.asarray(rng.uniform(0.5, 1.5, 9), jnp.float32),
                       command=jnp.asarray(rng.uniform(-0.5, 0.5, 2), jnp.float32)) for _ in range(n)]
    st = random_states(mj_model, n, seed=seed, spread=0.15)
    obs = [_obs(q, 0.5 * v, 0.05 + 0.01 * i) for i, (q, v) in enumerate(st)]
    return ps, obs


def test_batch_matches_unbatched_and_compiles_once(mj_model, nominal, setup):
    ctl, lib, step = setup
    ps, obs = _batch(nominal, mj_model)
    css = [ctl.init(p, _obs(o.qpos, o.qvel, 0.0), stance_right=bool(i % 2)) for i, (p, o) in enumerate(zip(ps, obs))]
    stack = lambda xs: jax.tree_util.tree_map(lambda *a: jnp.stack(a), *xs)  # noqa: E731
    vstep = jax.jit(jax.vmap(ctl.step, in_axes=(0, 0, 0, None)))
    ub, csb, ib = vstep(stack(ps), stack(css), stack(obs), lib)
    for i in range(len(ps)):
        u, cs, info = step(ps[i], css[i], obs[i], lib)
        scale = 1 + np.abs(np.asarray(u)).max()
        np.testing.assert_allclose(np.asarray(ub[i]), np.asarray(u), atol=2e-4 * scale)
        np.testing.assert_allclose(np.asarray(ib.u_ff[i]), np.asarray(info.u_ff), atol=2e-4 * scale)
        assert bool(csb.stance_right[i]) == bool(cs.stance_right)
    # different values, same shapes: no recompilation of either function
    ps2, obs2 = _batch(nominal, mj_model, seed=5)
    vstep(stack(ps2), stack(css), stack(obs2), lib)
    for i in range(3):
        step(ps2[i], css[i], obs2[i], lib)
    assert vstep._cache_size() == 1
    assert step._cache_size() == 1


def test_realtime_step_matches_step_and_compiles_once(mj_model, nominal, setup):
    """RealtimeStep (gains and library compiled in, flat state) computes what controller.step computes,
    state included, over several control periods with an impact; new values do not recompile."""
    from hzd_jax.control.realtime import RealtimeStep

    ctl, lib, step = setup
    ps, obs = _batch(nominal, mj_model, n=4, seed=7)
    p = ps[0]
    rt = RealtimeStep(ctl, p, lib)
    cs = ctl.init(p, _obs(obs[0].qpos, obs[0].qvel, 0.0), v_last=(0.1, -0.05))
    flat = rt.init(obs[0].qpos, obs[0].qvel, 0.0, v_last=(0.1, -0.05), command=p.command)
    leaves = lambda c: [np.asarray(x, float) for x in jax.tree_util.tree_leaves(c)]  # noqa: E731
    for a, b in zip(leaves(rt.state(flat)), leaves(cs)):
        np.testing.assert_array_equal(a, b)
    impacts = 0
    for k, o in enumerate(obs):
        t = 0.1 + 0.15 * k  # crosses tau_max: at least one impact
        cmd = jnp.asarray([0.2 * k, -0.1], jnp.float32)
        u, cs, _ = step(p.replace(command=cmd), cs, _obs(o.qpos, o.qvel, t), lib)
        ur, flat = rt(flat, o.qpos, o.qvel, jnp.asarray(t, jnp.float32), cmd)
        scale = 1 + np.abs(np.asarray(u)).max()
        np.testing.assert_allclose(np.asarray(ur), np.asarray(u), atol=2e-4 * scale)
        for a, b in zip(leaves(rt.state(flat)), leaves(cs)):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
        impacts = int(cs.n_steps)
    assert impacts >= 1
    assert rt._step._cache_size() == 1


@pytest.mark.slow
def test_lab_adapter_matches_controller(mj_model, nominal, setup):
    """The interface wrapper gives the controller's torques with the Obs's command."""
    from hzd_jax.control.lab_adapter import LabWalkingController

    ctl, lib, step = setup
    lab = LabWalkingController(ctl, lib)
    q, v = random_states(mj_model, 1, seed=12, spread=0.1)[0]
    params = Params.default(nominal)
    cmd = jnp.asarray([0.3, -0.1], jnp.float32)
    lobs = Obs(jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32), jnp.asarray(0.07, jnp.float32), cmd)
    cs = lab.init(params, lobs)
    u_lab, _, linfo = jax.jit(lab.step)(params, cs, lobs)
    u, _, info = step(params.replace(command=cmd), cs, _obs(q, v, 0.07), lib)
    np.testing.assert_allclose(np.asarray(u_lab), np.asarray(u), atol=1e-5)
    np.testing.assert_allclose(np.asarray(linfo.tracking_error), np.asarray(info.y), atol=1e-6)
    assert float(linfo.phase) == pytest.approx(float(info.tau))


@pytest.mark.parametrize("lam", [0.9 * np.exp(1j * 2 * np.pi / 6), 1.05 * np.exp(1j * 2 * np.pi / 7), 0.6 + 0j])
def test_step_mode_recovers_a_known_return_map(lam):
    """step_mode on a synthetic second-order return map with known roots (plus a left/right alternation,
    an offset and small noise) returns the dominant root's modulus and period."""
    from hzd_jax.sim.metrics import step_mode

    if lam.imag:  # roots lam and its conjugate
        a, b = float(2 * lam.real), -float(abs(lam) ** 2)
    else:  # real roots lam and 0.1
        a, b = float(lam.real) + 0.1, -0.1 * float(lam.real)
    rng = np.random.default_rng(1)
    v = [0.3, 0.4, 0.25, 0.4]  # a kicked start (skipped by step_mode's skip=3), then the map
    for k in range(4, 60):
        v.append(a * (v[-1] - 0.3) + b * (v[-2] - 0.3) + 0.3 + 0.01 * (-1) ** k + rng.normal(0, 2e-3))
    m = step_mode(v)
    assert m["eig_abs"] == pytest.approx(abs(lam), abs=0.03)
    if lam.imag:
        assert m["period_steps"] == pytest.approx(2 * np.pi / np.angle(lam), rel=0.1)
    else:
        assert m["period_steps"] is None


def test_velocity_error_is_judged_after_each_command_change():
    """summarize(): a step counts when it ends > 3 s after the start and after the last command change;
    a synthetic record walks at exactly the command except for a transient after a 0 -> 0.5 m/s change at 5 s."""
    from types import SimpleNamespace

    from hzd_jax.sim.metrics import SETTLE_TIME, summarize

    dt, n = 0.001, 12000
    t = np.arange(n) * dt
    cmd = np.zeros((n, 2))
    cmd[t >= 5.0, 0] = 0.5
    v = cmd[:, 0].copy()
    v[(t >= 5.0) & (t < 7.0)] = 0.2  # 0.3 m/s behind within SETTLE_TIME of the change
    qpos = np.zeros((n, 23))
    qpos[:, 3] = 1.0  # heading 0
    qpos[1:, 0] = np.cumsum(v[:-1]) * dt
    impact = np.zeros(n, bool)
    impact[::400] = True  # a step every 0.4 s
    rec = SimpleNamespace(command=cmd, alive=np.ones(n, bool), qpos=qpos, ctrl=np.zeros((n, 10)),
                          impact=impact, tracking_error=np.zeros((n, 9)))
    s = summarize(rec, dt, n * dt)
    assert s["settle_time"] == SETTLE_TIME == 3.0
    assert s["velocity_error"] < 1e-9  # steps ending in (3, 5] s and in (8, 12) s
    # unjudged: the step 4.8-5.2 s averages 0.1 m/s against the command 0.5 at its end
    assert abs(s["velocity_error_unsettled"] - 0.4) < 1e-9
    judged = [x["t"] for x in s["step_velocities"] if x["judged"]]
    assert judged and all(3.0 < x <= 5.0 or x > 8.0 for x in judged) and any(x > 8.0 for x in judged)
    assert s["step_mode"] is None  # the command changes: no return map to fit
    rec.command = np.full((n, 2), 0.5)
    s2 = summarize(rec, dt, n * dt)
    assert set(s2["step_mode"]) == {"x", "y"} and s2["step_mode"]["x"]["n"] == len(s2["step_velocities"]) - 3


def test_step_velocity_of_the_planned_gaits_is_their_command():
    """The walking metric applied to the library's own planned motion (both domains, three strides)
    returns the gait's (vx, vy) to 3 mm/s from the second step on (heading: the stride's mean pelvis yaw).
    With the yaw at each step's start instead, the 1.2 m/s gait would read alternating lateral speed."""
    from pathlib import Path
    from types import SimpleNamespace

    from hzd_jax.control.gaits import load_gaits  # noqa: F401 (the library loader checks the model hash)
    from hzd_jax.sim.metrics import heading, step_velocities
    from hzd_jax.gaitlib.record import GaitRecord

    root = Path(__file__).resolve().parents[1] / "gaits" / "single"
    for name in ("gait_vx+1.20_vy+0.00.npz", "gait_vx+0.50_vy+0.00.npz", "gait_vx+1.20_vy+0.40.npz"):
        g = GaitRecord.load(root / name)
        dt = float(g.t[0][1] - g.t[0][0])
        segs, off = [], np.zeros(2)
        for k in range(6):  # three strides: the domains one after the other, each shifted to continue the last
            q = np.array(g.qpos[k % 2], float)
            q[:, :2] += off - q[0, :2]
            off = q[-1, :2]
            segs.append(q[:-1])
        qpos = np.concatenate(segs + [q[-1:]])
        impact = np.zeros(len(qpos), bool)
        impact[::len(segs[0])] = True
        rec = SimpleNamespace(alive=np.ones(len(qpos), bool), qpos=qpos,
                              command=np.tile([g.vx, g.vy], (len(qpos), 1)), impact=impact)
        v = np.array([v for _, v, _ in step_velocities(rec, dt)])
        assert len(v) == 6
        np.testing.assert_allclose(v[1:], np.tile([g.vx, g.vy], (5, 1)), atol=0.003, err_msg=name)
        np.testing.assert_allclose(v[0], [g.vx, g.vy], atol=0.05, err_msg=name)  # one step's yaw only
        if name.startswith("gait_vx+1.20_vy+0.00"):  # the start-of-step frame would misread it
            psi0 = heading(g.qpos[0][0])
            dp = g.qpos[0][-1, :2] - g.qpos[0][0, :2]
            vy_start = (-np.sin(psi0) * dp[0] + np.cos(psi0) * dp[1]) / (g.t[0][-1] - g.t[0][0])
            assert abs(vy_start) > 0.05


def test_command_rate_feedforward(mj_model, nominal, setup):
    """command_ff: the filtered command's rate is added to the base x, y acceleration target. With a
    constant command it changes nothing. During a ramp, u_ff and lambda change by eq. 20's solution for that
    extra base acceleration alone (eq. 20 is linear in D qdd + H), and the stance foot's horizontal force by
    about the robot's total mass times it (Newton; not exactly, eq. 20 is a least-squares solve)."""
    from hzd_jax.control import inverse_dynamics as idyn

    ctl, lib, step = setup
    q, v = random_states(mj_model, 1, seed=3, spread=0.0)[0]
    f = jnp.float32
    rate = 0.25
    base = Params.default(nominal, command=(0.2, -0.1)).replace(command_rate=jnp.full(2, rate, f),
                                                                command_ff=jnp.zeros(2, f))
    cs = ctl.init(base, _obs(q, v, 0.0))
    _, cs, _ = step(base, cs, _obs(q, v, 0.0), lib)
    on = base.replace(command_ff=jnp.ones(2, f))
    u0, _, i0 = step(base, cs, _obs(q, v, 0.001), lib)
    u1, _, i1 = step(on, cs, _obs(q, v, 0.001), lib)
    np.testing.assert_array_equal(np.asarray(u0), np.asarray(u1))  # constant command: no effect
    ramp = base.replace(command=jnp.asarray([1.0, 1.0], f))
    _, _, i0 = step(ramp, cs, _obs(q, v, 0.001), lib)
    _, _, i1 = step(ramp.replace(command_ff=jnp.asarray([1.0, 0.0], f)), cs, _obs(q, v, 0.001), lib)
    with jax.enable_x64(True):
        kl, kr, D, _ = nominal.evaluate(jnp.asarray(q), jnp.asarray(v))
        kin = kr if bool(cs.stance_right) else kl
        yaw = float(kin.sole_st_yaw)  # the command's frame
        a_world = rate * np.array([np.cos(yaw), np.sin(yaw)])
        dqdd = jnp.zeros(nominal.nv).at[:2].set(jnp.asarray(a_world))
        du, dlam = idyn.feedforward(D, jnp.zeros(nominal.nv), nominal.B(jnp.float64), kin.Jc, dqdd)
    np.testing.assert_allclose(np.asarray(i1.u_ff) - np.asarray(i0.u_ff), np.asarray(du), atol=2e-3)
    np.testing.assert_allclose(np.asarray(i1.lam) - np.asarray(i0.lam), np.asarray(dlam), atol=2e-2)
    # an axis whose filter is off passes a command step unfiltered, and the feed-forward stays 0 there
    off = ramp.replace(command_rate=jnp.asarray([0.0, rate], f))
    _, _, j0 = step(off, cs, _obs(q, v, 0.001), lib)
    _, _, j1 = step(off.replace(command_ff=jnp.asarray([1.0, 0.0], f)), cs, _obs(q, v, 0.001), lib)
    np.testing.assert_array_equal(np.asarray(j1.u_ff), np.asarray(j0.u_ff))
    mass = float(np.sum(mj_model.body_mass))
    dxy = np.asarray(i1.lam[:2]) - np.asarray(i0.lam[:2])
    assert abs(np.linalg.norm(dxy) / (mass * rate) - 1.0) < 0.05
    assert float(np.dot(dxy, a_world)) / (np.linalg.norm(dxy) * rate) > np.cos(np.radians(10))
