"""The robot walks: the controller on the shipped gait library, judged in MuJoCo C physics (an engine
independent of the controller's JAX model) by hzd walk's metric (control.metrics.summarize): survival,
step-averaged velocity within 0.1 m/s of the command after 3 s, output tracking, torques within the
motor limits.

Default tier: forward 0.5 m/s for 6 s (about half a minute). Slow tier: the issue's eight scenarios for
20 s (about five minutes). Both with the controller's defaults: the paper's gains, eq. 21 in the
decoupled form of the authors' released code (Params.pd_coupling 0). With the full stance-manifold
Jacobian (pd_coupling 1) forward 1.0 m/s falls in MuJoCo C; with 0 all eight pass (docs/results.md,
"Walking").
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hzd_jax.control.scenarios import SCENARIOS, schedule
from hzd_jax.gaitlib.library import default_library_path
from hzd_jax.model import assets, spec

LIB = default_library_path()

pytestmark = pytest.mark.skipif(not LIB.exists(), reason=f"no gait library at {LIB}")


def _walk(vx, vy, seconds, tmp_path=None, schedule=None):
    from hzd_jax.commands.walk import walk

    path = None
    if schedule is not None:
        path = tmp_path / "schedule.json"
        path.write_text(json.dumps(schedule))
    s, rec, _ = walk(vx, vy, seconds, library=str(LIB), schedule=None if path is None else str(path),
                     engine="mujoco")
    return s, rec


def _check_walked(s, rec, seconds):
    assert s["survived"] and s["seconds_walked"] == pytest.approx(seconds), s["seconds_walked"]
    assert not s["nan"] and s["pelvis_height_min"] > 0.8
    assert s["n_steps"] >= int(seconds / 0.4) - 3  # it stepped, about every 0.4 s
    assert s["n_steps_judged"] >= 5  # steps ending > 3 s after the start and after each command change
    assert s["velocity_error"] < 0.1, s["velocity_error"]
    # the applied torques stay within the motor limits (saturation), the commanded ones are reported
    lim = assets.load_model("flat").actuator_ctrlrange[:, 1]
    assert (np.abs(np.asarray(rec.ctrl)).max(axis=0) <= lim + 1e-6).all()
    assert set(s["output_rms"]) == set(spec.OUTPUT_NAMES)


def test_walks_forward_with_the_papers_gains():
    s, rec = _walk(0.5, 0.0, 6.0)
    _check_walked(s, rec, 6.0)
    # the outputs track: leg lengths to a few mm, pelvis, leg and foot angles to about a hundredth of a
    # radian (measured over 20 s: at most 0.007 rad, 0.001 m; the swing foot pitch 0.08-0.20 rad per step
    # with pd_coupling 1 at 1.0 m/s)
    rms = s["output_rms"]
    assert rms["stance_leg_length"] < 0.005 and rms["swing_leg_length"] < 0.005
    assert max(rms[k] for k in ("pelvis_roll", "pelvis_pitch", "swing_leg_pitch", "swing_hip_roll",
                                "swing_foot_pitch")) < 0.02
    # and the robot moved forward at about the command: 0.5 m/s for 6 s
    x = np.asarray(rec.qpos)[:, 0]
    assert 2.4 < x[-1] - x[0] < 3.6


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_issue_scenarios_walk_20s(name, tmp_path):
    segs = SCENARIOS[name]
    if len(segs) > 1:  # the joystick: a schedule file for hzd walk
        s, rec = _walk(0.0, 0.0, 20.0, tmp_path, schedule=schedule(name))
    else:
        s, rec = _walk(*segs[0][1:], 20.0)
    _check_walked(s, rec, 20.0)

