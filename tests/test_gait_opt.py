"""HZD gait optimization: the per-node model against MuJoCo C, and a solved gait against the
paper's constraints and the simulator's inverse dynamics."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from hzd_jax.gaitlib import bezier
from hzd_jax.gaitlib.record import GaitRecord
from hzd_jax.gait.check import constraint_jacobian, dynamics_residual_mujoco
from hzd_jax.gait.model import WalkingModel, q_from_qpos
from hzd_jax.model import mirror, spec

from .conftest import random_states

GAITS = ["gaits/single/gait_vx+0.00_vy+0.00.npz", "gaits/single/gait_vx+0.00_vy+0.40.npz"]


@pytest.fixture(scope="module")
def wm(twin):
    return WalkingModel(twin)


@pytest.fixture(scope="module", params=GAITS, ids=["in_place", "lateral_0.4"])
def gait(request):
    """A symmetric (vy = 0, one domain + relabeling) and an asymmetric (two domains) solved gait."""
    from hzd_jax.model.assets import model_dir

    return GaitRecord.load(model_dir().parent / request.param)


def test_chart_roundtrip_and_rates(mj_model, wm):
    for qpos, v in random_states(mj_model, 10, seed=5, spread=0.2):
        q = q_from_qpos(qpos)
        back = np.asarray(wm.fqpos(q)).ravel()
        # same rotation (quaternion up to sign)
        assert min(np.abs(back - qpos).max(), np.abs(back[3:7] + qpos[3:7]).max() + np.abs(back[:3] - qpos[:3]).max()) < 1e-12
        h = 1e-6
        qp = qpos.copy()
        mujoco.mj_integratePos(mj_model, qp, v, h)
        fd = (q_from_qpos(qp) - q) / h
        np.testing.assert_allclose(np.asarray(wm.qdot(q, v)).ravel(), fd, atol=1e-4)


def test_dynamics_residual_vanishes_on_mujoco_forward_dynamics(mj_model, wm):
    """With the constraint forces off, a = MuJoCo's unconstrained qacc for (q, v, u) zeroes dyn."""
    m = mj_model
    d = mujoco.MjData(m)
    saved = m.opt.disableflags
    m.opt.disableflags = saved | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    try:
        rng = np.random.default_rng(6)
        for qpos, v in random_states(m, 10, seed=6, spread=0.2):
            u = rng.uniform(-1, 1, 10) * m.actuator_ctrlrange[:, 1]
            d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, v, u
            mujoco.mj_forward(m, d)
            for st in spec.SIDES:
                r = np.asarray(wm.dyn(st)(q_from_qpos(qpos), v, d.qacc, u, np.zeros(9))).ravel()
                assert np.abs(r).max() < 1e-8 * max(1.0, np.abs(d.qfrc_bias).max())
    finally:
        m.opt.disableflags = saved


def test_constraint_jacobian_of_the_check_matches_the_twin(mj_model, twin):
    """check.py builds J from MuJoCo's Jacobians independently of the twin: they agree."""
    m, d = mj_model, mujoco.MjData(mj_model)
    for qpos, _ in random_states(m, 10, seed=7, spread=0.2):
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        for st in spec.SIDES:
            Jt = np.vstack([np.asarray(twin.constraint(c)[1](qpos)) for c in (f"stance_{st}", "achilles", f"springs_{spec.other(st)}")])
            np.testing.assert_allclose(constraint_jacobian(m, d, st), Jt, atol=1e-10)


def test_gait_is_dynamically_consistent_with_mujoco(mj_model, gait):
    """mj_inverse along the solution reproduces its torques to within 1e-3 of the torque limit."""
    assert gait.stats["success"]
    assert dynamics_residual_mujoco(mj_model, gait) <= 1e-3


def test_gait_satisfies_table_I(mj_model, gait):
    m, d = mj_model, mujoco.MjData(mj_model)
    N = gait.qpos.shape[1]
    T = gait.t[0, -1]
    assert T == pytest.approx(0.4)
    lim = m.actuator_ctrlrange[:, 1]
    widths = []
    for i, st in enumerate(spec.SIDES):
        sw = spec.other(st)
        q, v = gait.qpos[i], gait.qvel[i]
        # average step velocity
        np.testing.assert_allclose((q[-1, :2] - q[0, :2]) / T, [gait.vx, gait.vy], atol=1e-6)
        assert q[:, 2].min() >= 0.80 - 1e-6
        assert np.all(np.abs(gait.ctrl[i]) <= lim + 1e-6)
        rng = m.jnt_range[1:]
        assert np.all(q[:, 7:] >= rng[:, 0] - 1e-6) and np.all(q[:, 7:] <= rng[:, 1] + 1e-6)
        fx, fy, fz, my = (gait.wrench[i, :, k] for k in (2, 3, 4, 5))
        assert np.all(fz >= -1e-6)
        assert np.all(np.hypot(fx, fy) <= 0.6 * fz + 1e-4)
        assert np.all(np.abs(my) <= spec.FOOT_LENGTH / 2 * fz + 1e-4)
        sw_sole = m.site(f"{sw}_sole").id
        z, vz = [], None
        for k in range(N):
            d.qpos[:], d.qvel[:] = q[k], v[k]
            mujoco.mj_forward(m, d)
            z.append(d.site_xpos[sw_sole][2])
            if k == N - 1:
                jp = np.zeros((3, m.nv))
                mujoco.mj_jacSite(m, d, jp, None, sw_sole)
                vz = (jp @ v[k])[2]
                width = d.site_xpos[m.site("left_sole").id][1] - d.site_xpos[m.site("right_sole").id][1]
        assert z[(N - 1) // 2] >= 0.14 - 1e-6
        assert abs(z[-1]) < 1e-6
        assert -0.40 - 1e-6 <= vz <= -0.10 + 1e-6
        widths.append(width)
        assert width >= 0.14 - 1e-6
        assert np.all(gait.alpha[i, 8] == 0.0)  # swing foot pitch = 0
    # step width on the cycle's mean (hzd_jax/gait/README.md); for vy = 0 both impacts are equal
    assert 0.14 - 1e-6 <= np.mean(widths) <= 0.35 + 1e-6
    if gait.vy == 0:
        assert widths[0] == pytest.approx(widths[1], abs=1e-3)


def test_outputs_follow_the_bezier(twin, gait):
    tau = gait.t[0] / gait.t[0, -1]
    for i, st in enumerate(spec.SIDES):
        y = twin.y(st)[0]
        ya = np.stack([np.asarray(y(gait.qpos[i, k])).ravel() for k in range(len(tau))])
        yd = bezier.evaluate(gait.alpha[i][None], tau[:, None])
        np.testing.assert_allclose(ya, yd, atol=1e-6)


def test_gait_is_periodic_through_impact_and_relabeling(gait, mj_model):
    """The right-stance domain starts where the left one ends (translated) and vice versa, except
    that the relabeling puts the old stance leg's springs at rest (paper Sec. II-C) with its tarsus
    re-solved so that its achilles rod stays closed; x0 is the physical state before that reset."""
    d = mujoco.MjData(mj_model)
    for i, old_stance in enumerate(spec.SIDES):
        j = 1 - i
        q_end = gait.qpos[i, -1]
        q_next = gait.qpos[j, 0]
        shift = q_end[:2] - q_next[:2]
        reset = [spec.qpos_index(old_stance, k) for k in ("shin", "heel_spring", "tarsus")]
        keep = [k for k in range(2, spec.NQ) if k not in reset]
        np.testing.assert_allclose(q_next[keep], q_end[keep], atol=1e-6)
        np.testing.assert_allclose(q_next[reset[:2]], 0.0, atol=1e-9)
        assert np.linalg.norm(shift) > 0.1  # the step was taken (step width)
        x0 = gait.x0[j, :spec.NQ]
        np.testing.assert_allclose(x0[reset], q_end[reset], atol=1e-6)
        np.testing.assert_allclose(x0[keep], q_next[keep], atol=1e-9)
        np.testing.assert_allclose(gait.x0[j, spec.NQ:], gait.qvel[j, 0], atol=1e-12)
    for qpos in gait.qpos.reshape(-1, spec.NQ):  # the rods stay closed (drift of the kept leg's rod)
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(mj_model, d)
        assert np.abs(d.ten_length - spec.ACHILLES_LENGTH).max() < 3e-4
    if gait.vy == 0:  # the two domains are mirror images
        np.testing.assert_allclose(gait.qpos[1] @ mirror.qpos_matrix().T, gait.qpos[0], atol=1e-9)


def test_ddq_regression_is_reported(gait):
    tau = gait.t[0] / gait.t[0, -1]
    fit = np.einsum("ikj,nj->ink", gait.ddq, bezier.basis(tau))
    err = np.abs(fit - gait.qacc).max()
    assert err == pytest.approx(gait.stats["regression_error_ddq"], rel=1e-6)


def test_impossible_request_gives_status_not_traceback(tmp_path):
    out = tmp_path / "g.npz"
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", "gait", "optimize", "--vx", "7", "--vy", "0",
                        "--out", str(out), "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "vx = 7.0" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_cold_solve_and_infeasible_request(tmp_path):
    """(0, 0) converges from a cold start; vx = 5 m/s ends with IPOPT's status and no file."""
    out = tmp_path / "g.npz"
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", "gait", "optimize", "--vx", "0", "--vy", "0",
                        "--out", str(out), "--json"], capture_output=True, text=True, timeout=900)
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == 0 and s["success"] and s["max_constraint_violation"] <= 1e-6 and out.exists()
    bad = tmp_path / "bad.npz"
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", "gait", "optimize", "--vx", "5", "--vy", "0",
                        "--out", str(bad), "--max-iter", "300", "--json"], capture_output=True, text=True, timeout=900)
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == 1 and not s["success"] and s["status"] and s["explanation"] and not bad.exists()
