"""Left/right relabeling of the state (the paper's relabeling matrix R, eq. 7).

Reflection through the pelvis's sagittal (x-z) plane: positions (x, y, z) ->
(x, -y, z); the pelvis orientation quaternion (w, x, y, z) -> (w, -x, y, -z);
angular velocity (axial vector) (wx, wy, wz) -> (-wx, wy, -wz); the legs swap,
with hip roll and hip yaw changing sign (their axes lie in the mirror plane) and
every pitch-like joint keeping its sign (its axis is normal to the mirror plane
and both legs' axes point the same way). The map is linear: qpos' = Rq qpos,
qvel' = Rv qvel, and an involution (R R = I).
"""

from __future__ import annotations

import numpy as np

from . import spec

_FLIP = {"hip_roll", "hip_yaw"}


def _leg_block(n0_left: int, n0_right: int, size: int) -> np.ndarray:
    R = np.zeros((size, size))
    for i, j in enumerate(spec.LEG_JOINTS):
        s = -1.0 if j in _FLIP else 1.0
        R[n0_left + i, n0_right + i] = s
        R[n0_right + i, n0_left + i] = s
    return R


def qpos_matrix() -> np.ndarray:
    """Rq (23, 23)."""
    R = _leg_block(spec.QPOS_LEG0["left"], spec.QPOS_LEG0["right"], spec.NQ)
    R[:7, :7] = np.diag([1, -1, 1, 1, -1, 1, -1])
    return R


def qvel_matrix() -> np.ndarray:
    """Rv (22, 22)."""
    R = _leg_block(spec.QVEL_LEG0["left"], spec.QVEL_LEG0["right"], spec.NV)
    R[:6, :6] = np.diag([1, -1, 1, -1, 1, -1])
    return R


def actuator_matrix() -> np.ndarray:
    """Ru (10, 10): motor torques relabeled like the actuated joints."""
    n = len(spec.ACTUATED_JOINTS)
    R = np.zeros((2 * n, 2 * n))
    for i, j in enumerate(spec.ACTUATED_JOINTS):
        s = -1.0 if j in _FLIP else 1.0
        R[i, n + i] = s
        R[n + i, i] = s
    return R


#: Output sign under relabeling: y(mirror q, stance=other) = OUTPUT_SIGN * y(q, stance).
OUTPUT_SIGN = np.array([-1, 1, -1, 1, 1, 1, -1, -1, 1], dtype=float)


def mirror_state(qpos, qvel):
    return qpos_matrix() @ qpos, qvel_matrix() @ qvel
