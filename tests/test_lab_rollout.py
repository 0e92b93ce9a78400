"""The rollout engine (MJX, float32) against the same loop written out by hand in MuJoCo C (float64) and
against the engine's own MuJoCo C path,
its running metrics against the recorded frames, NaN isolation between robots, and an analytic step count.

One compiled rollout (4 robots x 0.5 s, every control step recorded) is shared by all tests here and
has the shapes of the sweep test's, so that one reuses it through the persistent compilation cache.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from hzd_jax.interface import CAUSES, STEP_TIME
from hzd_jax.lab import config, plant, sweep
from hzd_jax.sim import engine, metrics
from hzd_jax.model import spec

DURATION = 0.5
DROP = 0.10  # [m]
CFG = config.SweepConfig(name="rollout_test", duration=DURATION, record_hz=1000, chunk_size=4)


def _sample(**kw):
    p = {k: s.default for k, s in config.PARAMS.items()}
    p.update({k.replace("__", "."): v for k, v in kw.items()})
    return p


SAMPLES = [
    _sample(push__force=80.0, push__direction=90.0, push__time=0.1, push__duration=0.1, push__phase=0.3,
            plant__mass_scale=1.1, plant__spring_scale=0.9),
    _sample(sensing__delay=3, sensing__qpos_noise=0.002, sensing__qvel_noise=0.05, plant__friction=0.6,
            plant__motor_scale=0.9, gains__kp_scale=0.8, gains__kd_scale=1.2, plant__damping_scale=2.0),
    _sample(),  # dropped from 10 cm
    _sample(),  # lane 3: NaN (call A) or tilted so that it falls (call B)
]


def _tilted(q):
    q = q.copy()
    a = np.deg2rad(40.0)
    q[3:7] = (np.cos(a / 2), np.sin(a / 2), 0.0, 0.0)
    q[2] += 0.1
    return q


@pytest.fixture(scope="module")
def runs():
    sweep.setup_jax()
    g = sweep._Group(CFG, "plane")
    mx, in_axes, dxb, robot, mass = g.inputs([0, 1, 2, 3], SAMPLES, noise_seed=11)
    q0 = np.asarray(dxb.qpos).copy()
    q0[2, 2] += DROP
    qa, qb = q0.copy(), q0.copy()
    qa[3, 7] = np.nan
    qb[3] = _tilted(q0[3])
    out = {}
    for name, q in (("A", qa), ("B", qb)):
        dx = dxb.replace(qpos=jnp.asarray(q, dxb.qpos.dtype))
        met, traj = g(mx, in_axes, dx, robot)
        out[name] = ({f.name: np.asarray(getattr(met, f.name)) for f in dataclasses.fields(met)},
                     {f.name: np.asarray(getattr(traj, f.name)) for f in dataclasses.fields(traj)}, q)
    return g, robot, mass, out


def c_closed_loop(g, robot, i, q0, n_steps):
    """The same closed loop in MuJoCo C: delay buffer, noise (the same JAX draws), PD hold with the
    controller's nominal gears, pelvis push, the robot's plant fields. Returns (qpos (n, 23), fail time or None)."""
    m = g.m.__copy__()
    for f, v in plant.randomize(g.m, "plane", [SAMPLES[i]]).items():
        getattr(m, f)[...] = v[0]
    d = mujoco.MjData(m)
    mujoco.mj_setConst(m, d)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    p = SAMPLES[i]
    cp = jax.tree_util.tree_map(lambda x: np.asarray(x[i], np.float64), robot.ctrl_params)
    gear = g.m.actuator_gear[:, 0]  # nominal: the controller does not know the plant's motors
    lo, hi = g.m.actuator_ctrlrange[:, 0], g.m.actuator_ctrlrange[:, 1]
    qa, va = np.asarray(spec.ACTUATED_QPOS), np.asarray(spec.ACTUATED_QVEL)
    key = robot.key[i]
    delay = int(p["sensing.delay"])
    buf = [np.concatenate([d.qpos, d.qvel])] * (config.MAX_DELAY + 1)
    az = np.deg2rad(p["push.direction"])
    force = p["push.force"] * np.array([np.cos(az), np.sin(az), 0.0])
    t0 = np.inf
    th = [m.site(f"{s}_{k}").id for s in spec.SIDES for k in ("toe", "heel")]
    pel = m.body("pelvis").id
    qs = []
    for k in range(n_steps):
        t = k * 1e-3
        buf = [np.concatenate([d.qpos, d.qvel])] + buf[:-1]
        meas = buf[delay]
        kq, kv = jax.random.split(jax.random.fold_in(key, k))
        qm = meas[:23] + p["sensing.qpos_noise"] * np.asarray(jax.random.normal(kq, (23,), jnp.float32), float)
        qm[3:7] /= np.linalg.norm(qm[3:7])
        vm = meas[23:] + p["sensing.qvel_noise"] * np.asarray(jax.random.normal(kv, (22,), jnp.float32), float)
        tau = -cp.kp * (qm[qa] - cp.q_ref[qa]) - cp.kd * vm[va]
        d.ctrl[:] = np.clip(cp.u_ff + tau / gear, lo, hi)
        if np.isinf(t0) and t >= p["push.time"] and (t / STEP_TIME) % 1.0 >= p["push.phase"]:
            t0 = t
        d.xfrc_applied[pel, :3] = force if t0 <= t < t0 + p["push.duration"] else 0.0
        mujoco.mj_step(m, d)
        mujoco.mj_step(m, d)
        qs.append(d.qpos.copy())
        height = d.qpos[2] - d.site_xpos[th, 2].min()
        tilt = np.arccos(np.clip(d.xmat[pel][8], -1, 1))
        if height < CFG.failure.min_height or tilt > np.deg2rad(CFG.failure.max_tilt_deg):
            return np.array(qs), (k + 1) * 1e-3
    return np.array(qs), None


@pytest.mark.parametrize("lane", [0, 1, 2])
def test_matches_mujoco_c(runs, lane):
    g, robot, _, out = runs
    _, traj, q = out["A"]
    qc, fail = c_closed_loop(g, robot, lane, q[lane], round(DURATION * 1000))
    assert fail is None
    qj = traj["qpos"][lane]
    assert np.abs(qj[:, :3] - qc[:, :3]).max() < 3e-3  # pelvis position [m]
    assert np.abs(qj[:, 7:] - qc[:, 7:]).max() < 3e-2  # joints [rad]
    if lane == 0:  # the push moved the robot sideways (+y), and only after it started
        push = traj["push"][0].astype(bool)
        t_on = np.nonzero(push)[0][0] * 1e-3
        assert t_on == pytest.approx(0.12, abs=1.5e-3)  # first step at t >= 0.1 s with phase >= 0.3
        assert push.sum() == 100
        assert qc[-1, 1] - qc[0, 1] > 0.01


def test_fall_time_and_cause_match_mujoco_c(runs):
    g, robot, _, out = runs
    met, traj, q = out["B"]
    _, fail = c_closed_loop(g, robot, 3, q[3], round(DURATION * 1000))
    assert fail is not None
    assert met["alive"][3] == np.False_ and CAUSES[met["cause"][3]] == "fall"
    assert met["fail_time"][3] == pytest.approx(fail, abs=0.01)
    assert met["n"][3] == round(met["fail_time"][3] * 1000) - 1


def test_nan_robot_is_flagged_and_isolated(runs):
    _, _, mass, out = runs
    ma, mb = out["A"][0], out["B"][0]
    assert CAUSES[ma["cause"][3]] == "nan" and ma["fail_time"][3] == pytest.approx(1e-3)
    assert ma["n"][3] == 0
    cols = metrics.finalize(ma, DURATION, mass)
    assert cols["nan"][3] and not cols["survived"][3]
    for k in ("vel_rmse", "out_rmse", "tau_rms", "score"):
        assert np.isfinite(cols[k]).all(), k  # frozen before any NaN entered the sums
    for k in ma:  # robots 0-2 are bit-for-bit unaffected by what robot 3 does
        np.testing.assert_array_equal(ma[k][:3], mb[k][:3], err_msg=k)
    assert ma["alive"][:3].all()


def test_running_metrics_equal_frame_sums(runs):
    """Running sums in the scan vs the same quantities computed from the recorded frames (every step)."""
    _, _, mass, out = runs
    met, traj, _ = out["A"]
    cols = metrics.finalize(met, DURATION, mass)
    dt = 1e-3
    for i in range(3):
        v = traj["qvel"][i]
        tau = traj["tau"][i]
        np.testing.assert_allclose(cols["vel_rmse"][i], np.sqrt(np.mean(np.sum((v[:, :2] - traj["command"][i]) ** 2, 1))), rtol=1e-4)
        np.testing.assert_allclose(cols["out_rmse"][i], np.sqrt(np.mean(np.mean(traj["tracking_error"][i] ** 2, 1))), rtol=1e-4)
        for j, a in enumerate(spec.ACTUATOR_NAMES):
            np.testing.assert_allclose(cols[f"tau_rms_{a}"][i], np.sqrt(np.mean(tau[:, j] ** 2)), rtol=1e-4)
            np.testing.assert_allclose(cols[f"tau_peak_{a}"][i], np.abs(tau[:, j]).max(), rtol=1e-6)
        e = np.sum(np.abs(tau * v[:, np.asarray(spec.ACTUATED_QVEL)])) * dt
        np.testing.assert_allclose(cols["energy"][i], e, rtol=1e-4)
        assert cols["survived"][i] and np.isnan(cols["fail_time"][i])
    assert mass[0] == pytest.approx(1.1 * mass[2])


def test_step_count_of_a_drop(runs):
    """Dropped from 10 cm: both feet touch down (after more than MIN_AIR_TIME in the air, sooner than
    the pelvis would fall 10 cm: the legs hang lower in the air); the count equals the touchdowns
    after >= MIN_AIR_TIME in the air counted from the recorded contact flags."""
    _, _, _, out = runs
    met, traj, _ = out["A"]
    for i in range(3):
        c = np.vstack([np.ones((1, 2), bool), traj["contact"][i].astype(bool)])
        n = 0
        for s in range(2):
            air = 0.0
            for k in range(1, len(c)):
                if c[k, s] and not c[k - 1, s] and air >= engine.MIN_AIR_TIME - 1e-9:
                    n += 1
                air = 0.0 if c[k, s] else air + 1e-3
        assert met["steps"][i] == n
    assert met["steps"][2] >= 2 and met["steps"][0] == 0 and met["steps"][1] == 0
    first = np.argmax(traj["contact"][2].any(axis=1)) * 1e-3
    assert engine.MIN_AIR_TIME < first < np.sqrt(2 * DROP / 9.81)
    assert met["slip"][2] < 0.05 and met["slip"][1] < 0.01  # [m]: the bounce slides a little; standing does not


def test_engine_mujoco_path_matches_mjx(runs):
    """The engine's MuJoCo C path (rollout_mujoco: C physics, the same jitted sensing / controller / push /
    metrics code) reproduces the MJX rollout of lanes 0 and 1 (pushed, noisy, delayed, mismatched plants)."""
    g, robot, mass, out = runs
    met_j, traj_j, q = out["A"]
    for lane in (0, 1):
        m = g.m.__copy__()
        for f, v in plant.randomize(g.m, "plane", [SAMPLES[lane]]).items():
            getattr(m, f)[...] = v[0]
        r = jax.tree_util.tree_map(lambda x: x[lane], robot)
        met_c, traj_c = engine.rollout_mujoco(m, g.setup, g.ctl.controller, r, q[lane], np.zeros(m.nv))
        assert bool(met_c.alive) and traj_c.qpos.shape == traj_j["qpos"][lane].shape
        assert np.abs(traj_c.qpos[:, :3] - traj_j["qpos"][lane][:, :3]).max() < 3e-3
        assert np.abs(traj_c.qpos[:, 7:] - traj_j["qpos"][lane][:, 7:]).max() < 3e-2
        np.testing.assert_array_equal(traj_c.push, traj_j["push"][lane])  # the same push window
        cols_c = metrics.finalize({k: np.asarray(v)[None] for k, v in dataclasses.asdict(met_c).items()},
                                  DURATION, mass[lane:lane + 1])
        cols_j = metrics.finalize({k: v[lane:lane + 1] for k, v in met_j.items()}, DURATION, mass[lane:lane + 1])
        for k in ("vel_rmse", "tau_rms", "height_min", "energy"):
            assert cols_c[k][0] == pytest.approx(cols_j[k][0], rel=0.05, abs=1e-3), k


@dataclasses.dataclass(frozen=True)
class _Ticking:
    """The standing hold that declares a step's end every 7th control step (an event clock for the recorder)."""

    inner: object
    output_names: tuple = ()

    def init(self, params, obs):
        return self.inner.init(params, obs)

    def step(self, params, state, obs):
        ctrl, state, info = self.inner.step(params, state, obs)
        k = jnp.round(obs.time / 1e-3).astype(jnp.int32)
        return ctrl, state, dataclasses.replace(info, impact=(k % 7) == 3)


def _impacts_at(engine_path, every: int):
    """(fine, coarse) impact flags of one 0.2 s standing rollout recorded at 1 kHz and at 1 kHz / every."""
    from hzd_jax.control.stand import make_stand_spec
    from hzd_jax.model import assets

    m = assets.load_model("flat")
    ids = engine.scene_ids(m)
    sp = make_stand_spec(m)
    ctl = _Ticking(sp.controller, sp.controller.output_names)
    robot = engine.robot_inputs(sp.params, [0.0, 0.0], 30.0)
    key = m.key("stand")
    out = []
    for hz in (1000.0, 1000.0 / every):
        setup = engine.make_setup(m, ids, 0.2, hz)
        out.append(np.asarray(engine_path(m, setup, ctl, robot, key.qpos.copy(), np.zeros(m.nv)), bool))
    return out


def test_frames_below_1khz_keep_every_impact():
    """MuJoCo C path: a frame recorded every 4 control steps flags an impact iff one of its 4 steps did (the
    1 kHz record is the oracle); before, the frame kept its last step's flag and lost 3 of 4 step ends."""
    fine, coarse = _impacts_at(lambda m, s, c, r, q, v: engine.rollout_mujoco(m, s, c, r, q, v)[1].impact, 4)
    assert fine.sum() > 20 and len(coarse) * 4 == len(fine)
    np.testing.assert_array_equal(coarse, fine.reshape(-1, 4).any(axis=1))


@pytest.mark.slow
def test_mjx_frames_below_1khz_keep_every_impact():
    """The same on the MJX path (one compile per recording rate)."""
    from mujoco import mjx

    def mjx_path(m, setup, ctl, robot, q, v):
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        run = jax.jit(engine.make_rollout(m, setup, ctl))
        return run(mjx.put_model(m), mjx.put_data(m, d), robot)[1].impact

    fine, coarse = _impacts_at(mjx_path, 4)
    assert fine.sum() > 20
    np.testing.assert_array_equal(coarse, fine.reshape(-1, 4).any(axis=1))
