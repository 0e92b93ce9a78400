"""The walking controller's options against model mismatch (Params.ff_adapt_*, Params.out_ki).

Oracles: with the options off the new controller state does not enter the step at all (bit-identical
motor commands whatever it holds); theta scales the inverse-dynamics feedforward linearly; the leaky
output integral of a constant error against its closed form, its clamp, its freeze under saturation and
its mirror at an impact; and in MuJoCo C the torque-scale estimate converges to the motors' known
strength error 1 / motor_scale.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hzd_jax.control.controller import Obs, step_rate_error
from hzd_jax.model import mirror


@pytest.fixture(scope="module")
def walking(mj_model):
    from hzd_jax.control.lab_adapter import make_walking_spec
    from hzd_jax.gaitlib.library import default_library_path
    from hzd_jax.model import assets

    return make_walking_spec(mj_model, default_library_path(), model_hash=assets.file_hash())


@pytest.fixture(scope="module")
def step_setup(walking):
    ctl, lib = walking.controller.walking, walking.controller.library
    q, v = walking.initial_state(np.array([0.3, 0.0]))
    rng = np.random.default_rng(0)
    v = v + rng.normal(0.0, 0.05, v.shape)  # off the gait: nonzero output errors
    obs = Obs(jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32), jnp.asarray(0.1, jnp.float32),
              jnp.zeros(2, jnp.float32))
    params = walking.params.replace(command=jnp.asarray([0.3, 0.0], jnp.float32))
    state = ctl.init(params, obs.replace(time=jnp.zeros((), jnp.float32)), v_last=jnp.asarray([0.3, 0.0]))
    return ctl, lib, jax.jit(lambda p, s, o: ctl.step(p, s, o, lib)), params, state, obs


def test_options_off_ignore_their_state(step_setup):
    """ff_adapt_gain 0 and out_ki 0 (the paper preset): whatever theta and the integral hold, the motor
    command is the same, bit for bit; theta reads 1 and the integral holds."""
    ctl, lib, step, params, state, obs = step_setup
    ctrl0, new0, info0 = step(params, state, obs)
    odd = state.replace(ff_scale=jnp.asarray(1.3, jnp.float32), out_int=jnp.arange(9, dtype=jnp.float32))
    p_odd = params.replace(ff_adapt_leak=jnp.asarray(3.0), out_int_leak=jnp.asarray(2.0),
                           out_int_limit=jnp.asarray(50.0))
    ctrl1, new1, info1 = step(p_odd, odd, obs)
    np.testing.assert_array_equal(np.asarray(ctrl1), np.asarray(ctrl0))
    np.testing.assert_array_equal(np.asarray(info1.u_ff), np.asarray(info0.u_ff))
    assert float(new1.ff_scale) == 1.0 and float(info1.ff_scale) == 1.0  # off: theta is 1
    np.testing.assert_array_equal(np.asarray(new1.out_int), np.arange(9))
    assert float(new0.ff_scale) == 1.0 and not np.any(np.asarray(new0.out_int))


def test_gait_select_limit_is_the_clipped_step_velocity(step_setup):
    """gait_select_limit L: the controller selects the gait (and refers v~ and the foot placement) at v_bar_{k-1}
    clipped to v^d +- L. Oracle: a state whose v_bar_{k-1} is 1 m/s off the command, with L, gives bit for bit the
    motor command of the state whose v_bar_{k-1} already is the clipped value, without L; L 0 (off) is v_bar_{k-1}."""
    ctl, lib, step, params, state, obs = step_setup
    vd = params.command  # the filter passes a constant command unchanged
    L = jnp.asarray([0.3, 0.2], jnp.float32)
    lim = params.replace(gait_select_limit=L)
    far = state.replace(v_last=vd + jnp.asarray([1.0, -0.5], jnp.float32))
    near = state.replace(v_last=jnp.stack([vd[0] + L[0], vd[1] - L[1]]))  # the clipped value, in float32 as in step
    ctrl_far, new_far, info_far = step(lim, far, obs)
    ctrl_near, _, info_near = step(params, near, obs)
    np.testing.assert_array_equal(np.asarray(ctrl_far), np.asarray(ctrl_near))
    np.testing.assert_array_equal(np.asarray(info_far.delta), np.asarray(info_near.delta))
    np.testing.assert_array_equal(np.asarray(new_far.v_last), np.asarray(far.v_last))  # the memory keeps the raw average
    ctrl_off, _, _ = step(params, far, obs)
    assert np.abs(np.asarray(ctrl_off) - np.asarray(ctrl_near)).max() > 1e-3  # off: the far gait is used
    inside = state.replace(v_last=vd + jnp.asarray([0.1, -0.1], jnp.float32))  # within L: the limit changes nothing
    np.testing.assert_array_equal(np.asarray(step(lim, inside, obs)[0]), np.asarray(step(params, inside, obs)[0]))


def test_theta_scales_the_feedforward(step_setup):
    """With the estimate on, u_ff is theta times the nominal model's, and theta = 1 gives the paper's step."""
    ctl, lib, step, params, state, obs = step_setup
    _, _, info0 = step(params, state, obs)
    on = params.replace(ff_adapt_gain=jnp.asarray(2.0, jnp.float32))
    ctrl1, _, info1 = step(on, state, obs)
    np.testing.assert_allclose(np.asarray(info1.u_ff), np.asarray(info0.u_ff), rtol=1e-6, atol=1e-6)
    _, new2, info2 = step(on, state.replace(ff_scale=jnp.asarray(1.2, jnp.float32)), obs)
    np.testing.assert_allclose(np.asarray(info2.u_ff), 1.2 * np.asarray(info0.u_ff), rtol=1e-5, atol=1e-5)
    # one update: theta moves by dt (gain r - leak (theta - 1)) within its bounds
    assert float(info2.ff_scale) == pytest.approx(1.2)
    assert abs(float(new2.ff_scale) - 1.2) <= ctl.control_dt * 2.0 * 1.0 + 1e-6


def test_theta_scales_the_pd_torque_with_ff_adapt_pd(step_setup):
    """ff_adapt_pd w: the motor command before saturation is theta u_ff + (1 + w (theta - 1)) u_pd, so with w 1 it is
    theta x the command at theta 1, and with w 0.5 the mean of the commands at w 0 and w 1 (linear in w)."""
    ctl, lib, step, params, state, obs = step_setup
    on = params.replace(ff_adapt_gain=jnp.asarray(2.0, jnp.float32))
    _, _, at1 = step(on, state, obs)
    heavy = state.replace(ff_scale=jnp.asarray(1.3, jnp.float32))
    u = {w: np.asarray(step(on.replace(ff_adapt_pd=jnp.asarray(w, jnp.float32)), heavy, obs)[2].u) for w in (0.0, 0.5, 1.0)}
    np.testing.assert_allclose(u[1.0], 1.3 * np.asarray(at1.u), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(u[0.5], 0.5 * (u[0.0] + u[1.0]), rtol=1e-5, atol=1e-5)
    assert np.abs(u[1.0] - u[0.0]).max() > 1e-2  # the PD share is not negligible here
    # the estimate off (ff_adapt_gain 0): w changes nothing, bit for bit
    off = [np.asarray(step(params.replace(ff_adapt_pd=jnp.asarray(w, jnp.float32)), heavy, obs)[0]) for w in (0.0, 1.0)]
    np.testing.assert_array_equal(off[0], off[1])


def test_fast_heel_cap_follows_the_step_rate(walking):
    """foot_moment_cap_heel_fast c_f: the toe-up stance foot bound is c (l/2) lambda_z with c = c_h + (c_f - c_h)
    (rho - 1) / (rho_max - 1), rho the phase rate, so the capped command scales by c / c_h: c_f at the fastest phase
    (a backward error far past the dead band), between c_h and c_f at a middle rate (rho recomputed here from v~
    with step_rate_error); with the error inside the dead band (rho 1), or with c_h 0 (the heel cap off), c_f
    changes nothing, bit for bit."""
    ctl, lib = walking.controller.walking, walking.controller.library
    q, v = walking.initial_state(np.zeros(2))
    step = jax.jit(lambda p, s, o: ctl.step(p, s, o, lib))
    params = walking.params.replace(command=jnp.zeros(2, jnp.float32), step_rate_gain=jnp.asarray(1.5, jnp.float32),
                                    step_rate_max=jnp.asarray(2.5, jnp.float32),
                                    foot_moment_cap_heel=jnp.asarray(0.4, jnp.float32))
    rates = []
    # the pelvis 1.5 m/s backward: rho clipped at 2.5; 0.7 m/s: a middle rate; 1.5 m/s inside a 5 m/s dead band: rho 1
    for vx, dead in ((-1.5, 0.1), (-0.7, 0.1), (-1.5, 5.0)):
        p = params.replace(step_rate_dead=jnp.asarray(dead, jnp.float32))
        vel = np.array(v, np.float32)
        vel[0] = vx
        obs = Obs(jnp.asarray(q, jnp.float32), jnp.asarray(vel), jnp.asarray(0.1, jnp.float32), jnp.zeros(2, jnp.float32))
        state = ctl.init(p, obs.replace(time=jnp.zeros((), jnp.float32)), v_last=jnp.zeros(2))
        c0, _, info = step(p, state, obs)
        c1, _, _ = step(p.replace(foot_moment_cap_heel_fast=jnp.asarray(0.25, jnp.float32)), state, obs)
        err = float(step_rate_error(info.v_tilde - p.command, p.step_rate_weight, p.step_rate_backward))
        rho = 1.0 + min(max(1.5 * (err - dead), 0.0), 1.5)
        rates.append(rho)
        foot = ctl.foot_right if bool(info.stance_right) else ctl.foot_left
        assert float(info.u[foot]) > float(c0[foot]) > 0.0  # the toe-up bound binds
        if rho == 1.0:
            np.testing.assert_array_equal(np.asarray(c1), np.asarray(c0))
        c = 0.4 + (0.25 - 0.4) * (rho - 1.0) / 1.5
        assert float(c1[foot]) == pytest.approx(c / 0.4 * float(c0[foot]), rel=1e-4)
        off = p.replace(foot_moment_cap_heel=jnp.asarray(0.0, jnp.float32))  # the heel cap off: c_f is ignored
        np.testing.assert_array_equal(np.asarray(step(off, state, obs)[0]),
                                      np.asarray(step(off.replace(foot_moment_cap_heel_fast=jnp.asarray(0.25)), state, obs)[0]))
    assert rates[0] == 2.5 and 1.3 < rates[1] < 2.2 and rates[2] == 1.0, rates


def test_reference_shifts_the_learning_signal(step_setup):
    """ff_adapt_ref rho: theta learns from r - rho, so one update in the learning window moves theta by exactly
    -dt gain rho more than without it (r is the same: theta's first use is the same)."""
    ctl, lib, step, params, state, obs = step_setup
    gain, rho = 4.0, -0.05
    on = params.replace(ff_adapt_gain=jnp.asarray(gain, jnp.float32))
    mid = obs.replace(time=jnp.asarray(0.15, jnp.float32))  # tau 0.375: inside the learning window
    _, s0, i0 = step(on, state, mid)
    _, s1, i1 = step(on.replace(ff_adapt_ref=jnp.asarray(rho, jnp.float32)), state, mid)
    np.testing.assert_array_equal(np.asarray(i1.u), np.asarray(i0.u))  # the step itself is unchanged
    assert float(s0.ff_scale) != 1.0  # it learned
    assert float(s1.ff_scale) - float(s0.ff_scale) == pytest.approx(-ctl.control_dt * gain * rho, rel=1e-3)


def test_theta_bounds_hold(step_setup):
    """A huge gain pushes theta to a bound and never past it."""
    ctl, lib, step, params, state, obs = step_setup
    on = params.replace(ff_adapt_gain=jnp.asarray(1e4 - 1, jnp.float32), ff_adapt_min=jnp.asarray(0.8),
                        ff_adapt_max=jnp.asarray(1.25))
    mid = obs.replace(time=jnp.asarray(0.15, jnp.float32))  # tau 0.375: inside the learning window, before touch-down
    s = state
    for _ in range(5):
        _, s, _ = step(on, s, mid)
        assert 0.8 - 1e-6 <= float(s.ff_scale) <= 1.25 + 1e-6
    assert min(abs(float(s.ff_scale) - 0.8), abs(float(s.ff_scale) - 1.25)) < 1e-6  # it reached one


def test_output_integral_closed_form_clamp_and_freeze(step_setup):
    """Constant y (the same observation repeated): I_n = dt y (1 - a^n) / (1 - a), a = 1 - dt leak; the clamp
    |out_ki I| <= out_int_limit holds; with every motor saturated the integral does not move."""
    ctl, lib, step, params, state, obs = step_setup
    dt, leak, n = ctl.control_dt, 5.0, 40
    ki = jnp.full(9, 1e-3, jnp.float32)  # small: the PD torque barely changes, no motor saturates
    on = params.replace(out_ki=ki, out_int_leak=jnp.asarray(leak, jnp.float32), out_int_limit=jnp.asarray(1e3))
    _, s, info = step(on, state, obs)
    y = np.asarray(info.y, float)
    for _ in range(n - 1):
        _, s, info = step(on, s, obs)
    assert not bool(info.impact)
    a = 1.0 - dt * leak
    np.testing.assert_allclose(np.asarray(s.out_int), dt * y * (1 - a ** n) / (1 - a), rtol=2e-4, atol=1e-9)
    # clamp: a large gain and a small limit
    big = on.replace(out_ki=jnp.full(9, 1e4, jnp.float32), out_int_limit=jnp.asarray(0.05, jnp.float32),
                     out_int_leak=jnp.asarray(0.0, jnp.float32))
    s = state
    for _ in range(20):
        _, s, _ = step(big, s, obs)
        assert np.all(np.abs(1e4 * np.asarray(s.out_int)) <= 0.05 * (1 + 1e-5))
    assert np.any(np.abs(1e4 * np.asarray(s.out_int)) > 0.049)  # it reached the bound
    # freeze: every motor limited to 1e-4 N m saturates
    sat = on.replace(torque_limit=jnp.full(10, 1e-4, jnp.float32))
    _, s2, _ = step(sat, state.replace(out_int=jnp.full(9, 0.01, jnp.float32)), obs)
    np.testing.assert_array_equal(np.asarray(s2.out_int), np.full(9, 0.01, np.float32))


def test_output_integral_mirrors_at_impact(step_setup):
    """At an impact the stance and swing legs swap roles: the integral takes the mirror's output signs."""
    ctl, lib, step, params, state, obs = step_setup
    on = params.replace(out_ki=jnp.full(9, 1e-3, jnp.float32), out_int_limit=jnp.asarray(1e3))
    i0 = np.linspace(-0.02, 0.02, 9).astype(np.float32)
    late = obs.replace(time=jnp.asarray(0.41, jnp.float32))  # past tau_max: the time fallback ends the step
    _, s, info = step(on, state.replace(out_int=jnp.asarray(i0)), late)
    assert bool(info.impact)
    np.testing.assert_allclose(np.asarray(s.out_int), mirror.OUTPUT_SIGN * i0 + ctl.control_dt * np.asarray(info.y),
                               rtol=1e-5, atol=1e-8)


def test_estimate_converges_to_the_motor_scale_in_mujoco(walking, mj_model):
    """MuJoCo C, motors 25 % stronger than the nominal model (plant gear x 1.25): theta, relative to its value
    on the nominal plant (the model's own steady PD share), -> 1 / 1.25 = 0.8."""
    import mujoco

    from hzd_jax.interface import CONTROL_DT
    from hzd_jax.sim import engine as eng

    params = dataclasses.replace(walking.params, ff_adapt_gain=jnp.asarray(4.0, jnp.float32))
    q0, qd0 = walking.initial_state(np.zeros(2))
    late = {}
    for scale in (1.0, 1.25):
        m = mj_model.__copy__()
        m.actuator_gear[:, 0] *= scale
        mujoco.mj_setConst(m, mujoco.MjData(m))
        ids = eng.scene_ids(m)
        setup = eng.make_setup(m, ids, 5.0, 1.0 / CONTROL_DT, record_extra=True)
        robot = eng.robot_inputs(params, np.zeros(2), float(m.body_mass[ids.robot_bodies].sum()))
        met, traj = eng.rollout_mujoco(m, setup, walking.controller, robot, q0, qd0)
        assert bool(met.alive)
        theta = np.asarray(traj.extra.ff_scale)
        assert abs(theta[:100].mean() - 1.0) < 0.05  # it started from the model's scale
        late[scale] = theta[-2000:].mean()  # the last 2 s (1 kHz frames)
    assert abs(late[1.25] / late[1.0] - 0.8) < 0.03, late
    assert late[1.0] > 0.85  # the nominal plant's own bias is small


def _mujoco_runs(walking, m, cmd, seconds, variants, gain_scale=(1.0, 1.0), **push):
    """MuJoCo C runs of plant m from the gait's own state at cmd, one per variant {name: overrides} (over the
    default Params; K_p, K_d then scaled by gain_scale; push: robot_inputs' push arguments): {name: (alive, fail
    time)}."""
    from hzd_jax.lab.config import controller_schema
    from hzd_jax.lab.controller import apply_overrides
    from hzd_jax.sim import engine as eng

    ids = eng.scene_ids(m)
    q0, qd0 = walking.initial_state(cmd)
    setup = eng.make_setup(m, ids, seconds, 1.0)
    result = {}
    for name, extra in variants.items():
        params = apply_overrides(walking.params, controller_schema("walking"), extra, name)
        params = params.replace(kp=params.kp * gain_scale[0], kd=params.kd * gain_scale[1])
        robot = eng.robot_inputs(params, cmd, float(m.body_mass[ids.robot_bodies].sum()), **push)
        met, _ = eng.rollout_mujoco(m, setup, walking.controller, robot, q0, qd0)
        result[name] = (bool(met.alive), float(met.fail_time))
    return result


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["mass 0.8", "motor 1.2"])
def test_robust_preset_walks_a_plant_that_the_paper_preset_drops(walking, mj_model, plant):
    """MuJoCo C, flat ground, vx 0, 8 s: a plant 20 % lighter (every body's mass and inertia x 0.8) or with motors
    20 % stronger falls with the paper's parameters (the mismatch matters: measured at 1.8 s and 2.9 s) and walks
    with the `robust` preset (its gains and the feedforward's torque-scale estimate)."""
    import mujoco

    from hzd_jax.control.controller import PRESETS
    from hzd_jax.sim import engine as eng

    m = mj_model.__copy__()
    ids = eng.scene_ids(m)
    if plant == "mass 0.8":
        m.body_mass[ids.robot_bodies] *= 0.8
        m.body_inertia[ids.robot_bodies] *= 0.8
    else:
        m.actuator_gear[:, 0] *= 1.2
    mujoco.mj_setConst(m, mujoco.MjData(m))
    result = _mujoco_runs(walking, m, np.zeros(2), 8.0, {name: PRESETS[name] for name in ("paper", "robust")})
    alive = {name: r[0] for name, r in result.items()}
    assert alive == {"paper": False, "robust": True}, alive


@pytest.mark.slow
def test_heel_cap_and_step_rate_survive_a_push_from_behind(walking, mj_model):
    """MuJoCo C, flat ground, vx 0: 200 N for 0.1 s from behind (180 deg) at 3 s. `robust` falls within 0.5 s
    (the new stance foot spins about its heel at the eq. 4 cap: measured 0.23 s after the push); with the heel-side
    cap and the step-time adaptation (foot_moment_cap_heel 0.4, step_rate_gain 1 s/m) it walks on to 6 s."""
    from hzd_jax.control.controller import PRESETS

    option = {**PRESETS["robust"], "controller.foot_moment_cap_heel": 0.4, "controller.step_rate_gain": 1.0}
    result = _mujoco_runs(walking, mj_model, np.zeros(2), 6.0, {"robust": PRESETS["robust"], "option": option},
                          push_force=(-200.0, 0.0, 0.0), push_time=3.0, push_phase=0.5, push_duration=0.1)
    assert not result["robust"][0] and 3.0 < result["robust"][1] < 3.5, result
    assert result["option"][0], result


@pytest.mark.slow
def test_robust_preset_tracks_lateral_walking_in_mujoco(tmp_path):
    """MuJoCo C, nominal plant, lateral 0.3 m/s for 10 s: with the estimate unreferenced (ff_adapt_ref 0, the
    previous `robust`) theta settles about 4 % low and the step-averaged lateral velocity lags the command by more
    than the issue's 0.05 m/s; referenced to the nominal PD share (`robust`), theta reads about 1 and the error is
    within 0.05 m/s."""
    import json

    from hzd_jax.commands.walk import walk

    old = tmp_path / "old.json"
    old.write_text(json.dumps({"preset_of": "robust", "params": {"controller.ff_adapt_ref": 0.0}}))
    out = {}
    for name, kw in (("old", {"params_file": str(old)}), ("robust", {"preset": "robust"})):
        s, rec, _ = walk(0.0, 0.3, 10.0, engine="mujoco", **kw)  # the file's preset_of, or the preset: once
        assert s["survived"], name
        theta = np.asarray(rec.info.ff_scale)[-4000:].mean()  # the last 4 s (1 kHz frames)
        out[name] = (s["velocity_error"], float(theta))
    (e_old, th_old), (e_new, th_new) = out["old"], out["robust"]
    assert th_old < 0.975 and abs(th_new - 1.0) < 0.03, out
    assert e_old > 0.05 and e_new <= 0.05, out


@pytest.mark.slow
def test_sagittal_backward_step_rate_survives_a_sideways_push(walking, mj_model):
    """MuJoCo C, flat ground, vx 0: 150 N for 0.1 s from the right (90 deg, toward +y) at phase 0.1 after 3 s.
    With the heel cap and the step rate on the 2-norm of v~ - v^d the lateral error ends the next step early and
    its swing foot lands with the knee at its stop (measured: falls 0.38 s after the push on the unreferenced `robust`,
    1.5 s after it on the referenced one); `robust_push` (the
    step rate on the backward sagittal error only) walks on to 5 s."""
    from hzd_jax.control.controller import PRESETS

    norm2 = {**PRESETS["robust"], "controller.foot_moment_cap_heel": 0.4, "controller.step_rate_gain": 1.0}
    result = _mujoco_runs(walking, mj_model, np.zeros(2), 5.0, {"2-norm": norm2, "robust_push": PRESETS["robust_push"]},
                          push_force=(0.0, 150.0, 0.0), push_time=3.0, push_phase=0.1, push_duration=0.1)
    assert not result["2-norm"][0] and 3.0 < result["2-norm"][1] < 5.0, result
    assert result["robust_push"][0], result


@pytest.mark.slow
def test_robust_push_walks_the_grids_fast_edge_in_mujoco():
    """MuJoCo C, the (1.2, 0) gait from its own state, 20 s: with the paper's regulator the lateral step-to-step mode
    grows until a hip roll leaves its range (measured: `joint_limit` at 9.0 s); `robust_push`, whose lateral foot
    placement blends in the reduced model above 1.0 m/s (fp_model_speed), walks 20 s within the certificate's
    0.05 m/s (measured 0.018)."""
    from hzd_jax.commands.walk import walk

    paper, _, _ = walk(1.2, 0.0, 20.0, engine="mujoco")
    assert not paper["survived"] and paper["seconds_walked"] < 15.0, paper["seconds_walked"]
    s, _, _ = walk(1.2, 0.0, 20.0, engine="mujoco", preset="robust_push")
    assert s["survived"] and s["velocity_error"] <= 0.05, (s["survived"], s["velocity_error"])


@pytest.mark.slow
def test_pd_scaled_by_the_estimate_walks_a_heavy_plant_on_weak_motors(walking, mj_model):
    """MuJoCo C, flat ground, vx 0.6, 7 s: mass x 1.15 on motors x 0.82 (1.40 x the model's torque) with the output
    gains at 0.75 / 0.79 of `robust_push`'s (a draw of walk_robustness.yaml). With only the feedforward scaled a lateral
    step-to-step mode grows and the stance knee collapses on its torque limit (measured: `joint_limit` at 4.1 s);
    with the PD torque scaled by the estimate too (ff_adapt_pd 1) it walks."""
    import mujoco

    from hzd_jax.control.controller import PRESETS
    from hzd_jax.sim import engine as eng

    m = mj_model.__copy__()
    ids = eng.scene_ids(m)
    m.body_mass[ids.robot_bodies] *= 1.15
    m.body_inertia[ids.robot_bodies] *= 1.15
    m.actuator_gear[:, 0] *= 0.82
    mujoco.mj_setConst(m, mujoco.MjData(m))
    rp = PRESETS["robust_push"]
    result = _mujoco_runs(walking, m, np.array([0.6, 0.0]), 7.0,
                          {"robust_push": rp, "pd": {**rp, "controller.ff_adapt_pd": 1.0}}, gain_scale=(0.75, 0.79))
    assert not result["robust_push"][0] and 3.0 < result["robust_push"][1] < 5.0, result
    assert result["pd"][0], result


@pytest.mark.slow
def test_gait_select_limit_survives_a_forward_push_at_speed(walking, mj_model):
    """MuJoCo C, flat ground, vx 0.6: 200 N for 0.1 s forward (0 deg) at phase 0.5 after 3 s. `robust_push` selects
    the next-but-one gait from the pushed step's average (1.23 m/s), slows under it and falls (measured:
    `joint_limit` at 3.985 s); with the selection held within 0.3 m/s of the command it walks on to 6 s."""
    from hzd_jax.control.controller import PRESETS

    rp = PRESETS["robust_push"]
    result = _mujoco_runs(walking, mj_model, np.array([0.6, 0.0]), 6.0,
                          {"robust_push": rp, "limit": {**rp, "controller.gait_select_limit[x]": 0.3}},
                          push_force=(200.0, 0.0, 0.0), push_time=3.0, push_phase=0.5, push_duration=0.1)
    assert not result["robust_push"][0] and 3.0 < result["robust_push"][1] < 4.5, result
    assert result["limit"][0], result
