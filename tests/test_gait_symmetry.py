"""Mirroring a gait (vx, vy) -> (vx, -vy) gives a gait of the model at -vy."""

from __future__ import annotations

import numpy as np
import pytest

from hzd_jax.gait.check import dynamics_residual_mujoco
from hzd_jax.gaitlib.record import GaitRecord
from hzd_jax.gaitlib.symmetry import mirror_record
from hzd_jax.model import spec
from hzd_jax.model.assets import model_dir


@pytest.fixture(scope="module")
def gait():
    return GaitRecord.load(model_dir().parent / "gaits/single/gait_vx+0.50_vy+0.00.npz")


def test_mirror_is_an_involution(gait):
    back = mirror_record(mirror_record(gait))
    for k in ("alpha", "ddq", "p_xy", "v_xy", "u", "lam", "x0", "qpos", "qvel", "qacc", "ctrl", "wrench"):
        np.testing.assert_allclose(getattr(back, k), getattr(gait, k), atol=1e-12)


def test_mirrored_gait_is_dynamically_consistent(mj_model, gait):
    """The mirror of a vy = 0 gait is that gait itself, and it meets MuJoCo."""
    mg = mirror_record(gait)
    assert mg.vy == -gait.vy
    assert dynamics_residual_mujoco(mj_model, mg) < 1e-3
    # a vy = 0 gait is its own mirror (domains are each other's relabeling)
    np.testing.assert_allclose(mg.qpos, gait.qpos, atol=1e-9)


def test_mirrored_outputs_follow_the_bezier(twin, gait):
    from hzd_jax.gaitlib import bezier

    mg = mirror_record(gait)
    tau = mg.t[0] / mg.t[0, -1]
    for i, st in enumerate(spec.SIDES):
        ya = np.stack([np.asarray(twin.y(st)[0](mg.qpos[i, k])).ravel() for k in range(len(tau))])
        np.testing.assert_allclose(ya, bezier.evaluate(mg.alpha[i][None], tau[:, None]), atol=1e-6)
