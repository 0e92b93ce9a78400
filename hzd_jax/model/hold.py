"""The joint PD hold of the standing robot: motor commands that hold the actuated joints at a
reference pose (used to settle the standing keyframe; the rollout engine's standing controller is hzd_jax.control.stand).

The PD hold acts on the 10 motors only (springs and tarsus stay passive):
    tau_joint = Kp (q_ref - q) - Kd qdot,  ctrl = ctrl_ff + tau_joint / gear  (clipped to the motor limits).
"""

from __future__ import annotations

import numpy as np

from . import spec

#: Joint-side PD hold gains per actuated joint (hip roll, hip yaw, hip pitch, knee, foot),
#: [N m/rad] and [N m s/rad].
STAND_KP = (1000.0, 1000.0, 1000.0, 1000.0, 1000.0)
STAND_KD = (10.0, 10.0, 10.0, 10.0, 5.0)


def pd_hold_ctrl(m, qpos, qvel, q_ref, xp=np, ctrl_ff=0.0):
    """Motor commands (nu,) of the PD hold plus a constant feedforward ctrl_ff (nu,) [motor N m].

    Works on NumPy or JAX arrays (xp). The standing keyframe stores the static
    motor torques of its equilibrium as its ctrl, used as ctrl_ff.
    """
    qa = xp.asarray(spec.ACTUATED_QPOS)
    va = xp.asarray(spec.ACTUATED_QVEL)
    kp = xp.asarray(STAND_KP * 2)
    kd = xp.asarray(STAND_KD * 2)
    tau = kp * (q_ref[qa] - qpos[qa]) - kd * qvel[va]
    gear = xp.asarray(np.asarray(m.actuator_gear)[:, 0])
    lo, hi = (xp.asarray(np.asarray(m.actuator_ctrlrange)[:, i]) for i in (0, 1))
    return xp.clip(ctrl_ff + tau / gear, lo, hi)
