"""The standing robot, dropped 2 cm from its keyframe, settles and stays up under the joint PD hold
(hzd_jax.control.stand on the rollout engine), in MJX and in MuJoCo C."""

from __future__ import annotations

import numpy as np
import pytest

from hzd_jax.control import stand

SECONDS = 2.0


def _check(r):
    assert not r["nan"]
    assert r["survived"] and r["cause"] == "none"
    assert r["pelvis_height_min"] > 0.9  # settles, does not collapse (keyframe 0.950 m)
    assert abs(r["pelvis_height_final"] - 0.950) < 5e-3
    assert r["constraint_residual_max"] < 1e-3  # achilles within 1 mm of 0.5012 m


def test_stand_mujoco(mj_model):
    _check(stand.stand(mj_model, SECONDS, "mujoco"))


def test_stand_mjx(mj_model):
    r = stand.stand(mj_model, SECONDS, "mjx")
    _check(r)
    # MJX (float32) and MuJoCo C agree on where the robot comes to rest
    c = stand.stand(mj_model, SECONDS, "mujoco")
    assert r["pelvis_height_final"] == pytest.approx(c["pelvis_height_final"], abs=1e-3)


def test_without_hold_it_falls(mj_model):
    """The check can fail: with the motors off the robot does not stay up."""
    import mujoco

    d = mujoco.MjData(mj_model)
    mujoco.mj_resetDataKeyframe(mj_model, d, mj_model.key("stand").id)
    d.qpos[2] += stand.DROP_HEIGHT
    for _ in range(int(SECONDS / mj_model.opt.timestep)):
        d.ctrl[:] = 0
        mujoco.mj_step(mj_model, d)
    assert d.qpos[2] < 0.6 or not np.isfinite(d.qpos).all()
