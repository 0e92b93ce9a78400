"""Walking metrics of one recorded rollout (NumPy; a Record with a leading time axis)."""

from __future__ import annotations

import numpy as np

from ..model import spec
from .rollout import FALL_HEIGHT

#: Step-averaged velocity is judged after this time [s] (the issue's 3 s).
SETTLE_TIME = 3.0


def heading(qpos):
    """Pelvis yaw (...,) from qpos (..., 23) [rad]."""
    w, x, y, z = qpos[..., 3], qpos[..., 4], qpos[..., 5], qpos[..., 6]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def step_velocities(rec, dt: float):
    """Per completed step: (t_end [s], actual average pelvis velocity (2,) in the heading frame at the
    step's start [m/s], command at the step's end (2,) [m/s]). Steps are delimited by the controller's impacts."""
    alive = np.asarray(rec.alive, bool)
    imp = np.nonzero(np.asarray(rec.info.impact, bool) & alive)[0]
    out = []
    for a, b in zip(imp[:-1], imp[1:]):
        dp = rec.qpos[b, :2] - rec.qpos[a, :2]
        T = (b - a) * dt
        psi = heading(rec.qpos[a])
        c, s = np.cos(psi), np.sin(psi)
        v = np.array([c * dp[0] + s * dp[1], -s * dp[0] + c * dp[1]]) / T
        out.append((float(rec.t[b]), v, np.asarray(rec.command[b], float)))
    return out


def summarize(rec, dt: float, seconds: float) -> dict:
    """The `hzd walk` summary: survived, seconds_walked, velocity_error, output_rms, peak_torque, ..."""
    alive = np.asarray(rec.alive, bool)
    n_alive = int(alive.sum()) if alive.all() else int(np.argmin(alive))
    walked = n_alive * dt
    survived = bool(alive.all() and len(alive) * dt >= seconds - 1e-9)
    sl = slice(0, max(n_alive, 1))
    y = np.asarray(rec.info.y)[sl]
    rms = np.sqrt(np.mean(y ** 2, axis=0))
    u = np.asarray(rec.ctrl)[sl]
    steps = step_velocities(rec, dt)
    late = [(t, v, c) for t, v, c in steps if t > SETTLE_TIME]
    if late:
        err = np.array([v - c for _, v, c in late])
        verr = float(np.max(np.linalg.norm(err, axis=1)))
        verr_mean = float(np.mean(np.linalg.norm(err, axis=1)))
        verr_axes = np.max(np.abs(err), axis=0).tolist()
    else:
        verr = verr_mean = float("nan")
        verr_axes = [float("nan")] * 2
    return {
        "survived": survived,
        "seconds_walked": float(walked),
        "seconds": float(seconds),
        "velocity_error": verr,
        "velocity_error_mean": verr_mean,
        "velocity_error_xy_max": verr_axes,
        "n_steps": int(np.sum(np.asarray(rec.info.impact)[sl])),
        "output_rms": {n: float(r) for n, r in zip(spec.OUTPUT_NAMES, rms)},
        "peak_torque": {n: float(v) for n, v in zip(spec.ACTUATOR_NAMES, np.max(np.abs(u), axis=0))},
        "peak_torque_unit": "N m (motor side)",
        "pelvis_height_min": float(np.min(np.asarray(rec.qpos)[sl, 2])),
        "fall_height": FALL_HEIGHT,
        "nan": bool(not np.all(np.isfinite(np.asarray(rec.qpos)))),
        "step_velocities": [{"t": t, "v": v.tolist(), "command": c.tolist()} for t, v, c in steps],
    }


__all__ = ["summarize", "step_velocities", "heading", "SETTLE_TIME"]
