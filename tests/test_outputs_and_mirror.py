"""The nine outputs (JAX vs CasADi vs an independent MuJoCo C construction) and the relabeling map."""

from __future__ import annotations


import jax
import mujoco
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from hzd_jax.model import mirror, spec
from hzd_jax.model.tree import NumpyOps, bias_force, mass_matrix_numpy

from .conftest import random_states


@pytest.fixture(scope="module")
def states(mj_model):
    return random_states(mj_model, 20, seed=2, spread=0.2)


@pytest.fixture(scope="module")
def jax_fns(tree):
    from hzd_jax.model.jax_model import JaxModel

    jm = JaxModel(tree)
    with jax.enable_x64(True):
        y = jax.jit(jm.outputs)
        Jy = jax.jit(jm.outputs_jacobian)
    return y, Jy


def test_jax_outputs_match_casadi(twin, states, jax_fns):
    y_j, Jy_j = jax_fns
    with jax.enable_x64(True):
        for stance in spec.SIDES:
            y_c, Jy_c = twin.y(stance)
            for q, _ in states[:8]:
                qj = jax.numpy.asarray(q, dtype=jax.numpy.float64)
                np.testing.assert_allclose(np.asarray(y_j(qj, stance == "left")), np.asarray(y_c(q)).ravel(), atol=1e-6, rtol=0)
                np.testing.assert_allclose(np.asarray(Jy_j(qj, stance == "left")), np.asarray(Jy_c(q)), atol=1e-6, rtol=0)


def _oracle_outputs(m, q, stance):
    """The nine outputs built with MuJoCo C kinematics, scipy Euler angles and a bracketing root-finder."""
    d = mujoco.MjData(m)
    sw = spec.other(stance)

    def leg(side):
        qq = m.qpos0.copy()  # base at the origin, identity orientation: world = pelvis frame
        for j in ("hip_pitch", "knee"):
            qq[spec.qpos_index(side, j)] = q[spec.qpos_index(side, j)]
        tid = m.tendon(f"{side}_achilles").id

        def rod(t):
            qq[spec.qpos_index(side, "tarsus")] = t
            d.qpos[:] = qq
            mujoco.mj_kinematics(m, d)
            mujoco.mj_tendon(m, d)
            return d.ten_length[tid] - spec.ACHILLES_LENGTH

        rod(brentq(rod, 0.75, 3.0, xtol=1e-14))
        psi = d.site_xpos[m.site(f"{side}_hip_pitch").id] - d.site_xpos[m.site(f"{side}_foot_pitch").id]
        return psi

    d2 = mujoco.MjData(m)
    d2.qpos[:] = q
    mujoco.mj_kinematics(m, d2)
    yaw_p, pitch_p, roll_p = Rotation.from_quat(q[3:7], scalar_first=True).as_euler("ZYX")
    sole = Rotation.from_matrix(d2.site_xmat[m.site(f"{sw}_sole").id].reshape(3, 3)).as_euler("ZYX")
    psi_st, psi_sw = leg(stance), leg(sw)
    return np.array([
        roll_p, pitch_p, q[spec.qpos_index(stance, "hip_yaw")], np.linalg.norm(psi_st), np.linalg.norm(psi_sw),
        np.arctan2(psi_sw[0], psi_sw[2]), q[spec.qpos_index(sw, "hip_roll")], q[spec.qpos_index(sw, "hip_yaw")], sole[1],
    ])


def test_outputs_match_independent_construction(mj_model, twin, states):
    for stance in spec.SIDES:
        y_c, _ = twin.y(stance)
        for q, _ in states:
            np.testing.assert_allclose(np.asarray(y_c(q)).ravel(), _oracle_outputs(mj_model, q, stance), atol=1e-9)


def test_output_jacobian_vs_finite_differences(mj_model, twin, states):
    for stance in spec.SIDES:
        y_c, Jy_c = twin.y(stance)
        for q, v in states[:5]:
            h = 1e-6
            qp, qm = q.copy(), q.copy()
            mujoco.mj_integratePos(mj_model, qp, v, h)
            mujoco.mj_integratePos(mj_model, qm, v, -h)
            fd = (np.asarray(y_c(qp)) - np.asarray(y_c(qm))).ravel() / (2 * h)
            np.testing.assert_allclose(np.asarray(Jy_c(q)) @ v, fd, rtol=1e-6, atol=1e-7)


def test_mirror_is_an_involution():
    for R in (mirror.qpos_matrix(), mirror.qvel_matrix(), mirror.actuator_matrix()):
        np.testing.assert_array_equal(R @ R, np.eye(len(R)))


def test_mirrored_state_mirrors_kinematics_and_outputs(mj_model, twin, states):
    m, d, dm = mj_model, mujoco.MjData(mj_model), mujoco.MjData(mj_model)
    Rq = mirror.qpos_matrix()
    M = np.diag([1.0, -1.0, 1.0])
    for q, _ in states:
        d.qpos[:], dm.qpos[:] = q, Rq @ q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_kinematics(m, dm)
        for k in spec.SITE_KINDS:
            for s in spec.SIDES:
                a = d.site_xpos[m.site(f"{s}_{k}").id]
                b = dm.site_xpos[m.site(f"{spec.other(s)}_{k}").id]
                np.testing.assert_allclose(M @ a, b, atol=1e-11)
        for stance in spec.SIDES:
            y = np.asarray(twin.y(stance)[0](q)).ravel()
            ym = np.asarray(twin.y(spec.other(stance))[0](Rq @ q)).ravel()
            np.testing.assert_allclose(ym, mirror.OUTPUT_SIGN * y, atol=1e-9)


def test_mirrored_state_mirrors_dynamics(mj_model, tree, states):
    """D(Rq) = Rv D(q) Rv and H(Rq, Rv v) = Rv H(q, v) exactly: the model's pelvis is symmetrised
    (build.symmetric_pelvis) and the legs are mirror images."""
    Rq, Rv = mirror.qpos_matrix(), mirror.qvel_matrix()
    assert abs(mj_model.body_ipos[1, 1]) < 1e-15
    for q, v in states[:10]:
        D, Dm = mass_matrix_numpy(tree, q), mass_matrix_numpy(tree, Rq @ q)
        H, Hm = bias_force(tree, NumpyOps, q, v), bias_force(tree, NumpyOps, Rq @ q, Rv @ v)
        assert np.abs(Dm - Rv @ D @ Rv).max() <= 1e-10 * np.abs(D).max()
        assert np.abs(Hm - Rv @ H).max() <= 1e-10 * np.abs(H).max()