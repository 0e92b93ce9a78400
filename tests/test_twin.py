"""CasADi twin against MuJoCo C (float64) and against finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hzd_jax.model import spec
from hzd_jax.model.mjutil import full_mass_matrix

from .conftest import random_states

N_STATES = 100
REL = 1e-8


@pytest.fixture(scope="module")
def states(mj_model):
    return random_states(mj_model, N_STATES, seed=1)


def _rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / max(np.abs(b).max(), 1e-12)


def test_mass_matrix_and_bias_vs_mujoco(mj_model, twin, states):
    m, d = mj_model, mujoco.MjData(mj_model)
    worst_D = worst_H = 0.0
    for q, v in states:
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        worst_D = max(worst_D, _rel(twin.D(q), full_mass_matrix(m, d)))
        worst_H = max(worst_H, _rel(np.asarray(twin.H(q, v)).ravel(), d.qfrc_bias - d.qfrc_passive))
    assert worst_D <= REL
    assert worst_H <= REL


def test_bias_terms_separately(mj_model, twin, states):
    """Gravity alone (qvel = 0, springs at rest) and springs alone are right too."""
    m, d = mj_model, mujoco.MjData(mj_model)
    for q, v in states[:10]:
        d.qpos[:], d.qvel[:] = q, 0 * v
        mujoco.mj_forward(m, d)
        assert _rel(np.asarray(twin.H(q, 0 * v)).ravel(), d.qfrc_bias - d.qfrc_passive) <= REL
        np.testing.assert_allclose(-d.qfrc_passive[list(spec.SPRING_QVEL["left"])],
                                   [2300 * q[spec.qpos_index("left", "shin")], 2000 * q[spec.qpos_index("left", "heel_spring")]],
                                   rtol=1e-12)


def test_B_matrix(mj_model, twin):
    m, d = mj_model, mujoco.MjData(mj_model)
    d.ctrl[:] = 0.08 * np.arange(1, 11) * np.where(np.arange(10) % 2, -1, 1)  # inside every ctrlrange
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(twin.B @ d.ctrl, d.qfrc_actuator, rtol=1e-14)


@pytest.mark.parametrize("site", [f"{s}_{k}" for s in spec.SIDES for k in ("sole", "toe", "heel", "hip_pitch", "foot_pitch", "heel_spring_end")])
def test_site_positions_and_jacobians(mj_model, twin, states, site):
    m, d = mj_model, mujoco.MjData(mj_model)
    sid = m.site(site).id
    jp = np.zeros((3, m.nv))
    pos, jac = twin.pos(site), twin.jac(site)
    for q, _ in states:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jp, None, sid)
        assert np.abs(np.asarray(pos(q)).ravel() - d.site_xpos[sid]).max() <= 1e-12
        assert _rel(jac(q), jp) <= REL


def _integrate(m, q, v, h):
    out = q.copy()
    mujoco.mj_integratePos(m, out, v, h)
    return out


@pytest.mark.parametrize("which", ["stance_left", "stance_right", "achilles", "springs_left", "springs_right"])
def test_constraints_vs_finite_differences(mj_model, twin, states, which):
    """J v = d eta/dt and Jdot_qd = d(J v)/dt along q(t) = q + t v, by central differences."""
    m = mj_model
    eta, J, Jd = twin.constraint(which)
    h = 1e-6
    for q, v in states[:25]:
        Jq = np.asarray(J(q))
        fd = (np.asarray(eta(_integrate(m, q, v, h))) - np.asarray(eta(_integrate(m, q, v, -h)))).ravel() / (2 * h)
        np.testing.assert_allclose(Jq @ v, fd, rtol=1e-6, atol=1e-7)
        h2 = 1e-5
        fd2 = (np.asarray(J(_integrate(m, q, v, h2))) @ v - np.asarray(J(_integrate(m, q, v, -h2))) @ v) / (2 * h2)
        np.testing.assert_allclose(np.asarray(Jd(q, v)).ravel(), fd2, rtol=1e-5, atol=1e-6)


def test_achilles_constraint_matches_mujoco_tendon(mj_model, twin, states):
    """eta_achilles is the MJCF's tendon length minus 0.5012 m, and J its tendon Jacobian."""
    from hzd_jax.model.mjutil import tendon_jacobian

    m, d = mj_model, mujoco.MjData(mj_model)
    eta, J, _ = twin.constraint("achilles")
    tids = [m.tendon(f"{s}_achilles").id for s in spec.SIDES]
    for q, _ in states[:20]:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(np.asarray(eta(q)).ravel(), d.ten_length[tids] - spec.ACHILLES_LENGTH, atol=1e-12)
        assert _rel(J(q), tendon_jacobian(m, d)[tids]) <= REL


def test_stance_constraint_jacobian_matches_mujoco_translation(mj_model, twin, states):
    m, d = mj_model, mujoco.MjData(mj_model)
    _, J, _ = twin.constraint("stance_left")
    jp = np.zeros((3, m.nv))
    sid = m.site("left_sole").id
    for q, _ in states[:20]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jp, None, sid)
        assert _rel(np.asarray(J(q))[:3], jp) <= REL
