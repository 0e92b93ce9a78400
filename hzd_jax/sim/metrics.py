"""The one metrics module: per-rollout results columns from the engine's running sums (`finalize`),
and the step-by-step walking metrics of a recorded rollout (`step_velocities`, `walk_summary`), NumPy."""

from __future__ import annotations

import numpy as np

from ..model import spec
from ..interface import CAUSES, CONTROL_DT

G = 9.81  # [m/s^2]
#: Below this horizontal travel the cost of transport is undefined (NaN) [m].
MIN_COT_DISTANCE = 0.05


def finalize(met: dict, duration: float, mass: np.ndarray) -> dict:
    """Columns (each (n,)) from a dict of batched Metrics fields (NumPy).

    survived; fail_time [s] (NaN if survived); cause (str); nan (bool, NaN/exploding state);
    vel_rmse [m/s]; out_rmse [rad or m]; tau_rms, tau_peak [N m] over all motors and per motor
    (tau_rms_<actuator>, tau_peak_<actuator>); energy [J]; distance [m]; cot [-]
    (energy / (m g distance), NaN below MIN_COT_DISTANCE); steps; slip [m]; height_min [m];
    tilt_max_deg; achilles_max [m]; t_survived [s]; score in [0, 1] (higher is better: the
    survived fraction of the rollout, minus at most 0.01 for tracking error).
    """
    n = np.maximum(met["n"], 1).astype(float)
    alive = met["alive"].astype(bool)
    t_surv = np.where(alive, duration, met["fail_time"]).astype(float)
    out = {
        "survived": alive,
        "fail_time": np.where(alive, np.nan, met["fail_time"]).astype(float),
        "cause": np.array([CAUSES[c] for c in met["cause"]]),
        "nan": met["cause"] == CAUSES.index("nan"),
        "vel_rmse": np.sqrt(met["vel_sq"] / n),
        "out_rmse": np.sqrt(met["out_sq"] / n),
        "tau_rms": np.sqrt(met["tau_sq"].mean(axis=1) / n),
        "tau_peak": met["tau_peak"].max(axis=1),
    }
    for i, a in enumerate(spec.ACTUATOR_NAMES):
        out[f"tau_rms_{a}"] = np.sqrt(met["tau_sq"][:, i] / n)
        out[f"tau_peak_{a}"] = met["tau_peak"][:, i]
    dist = np.linalg.norm(met["p1"] - met["p0"], axis=1)
    out["energy"] = met["energy"].astype(float)
    out["distance"] = dist
    with np.errstate(divide="ignore", invalid="ignore"):
        out["cot"] = np.where(dist >= MIN_COT_DISTANCE, met["energy"] / (mass * G * dist), np.nan)
    out["steps"] = met["steps"].astype(int)
    out["slip"] = met["slip"].astype(float)
    out["height_min"] = met["height_min"].astype(float)
    out["tilt_max_deg"] = np.rad2deg(met["tilt_max"]).astype(float)
    out["achilles_max"] = met["achilles_max"].astype(float)
    out["t_survived"] = t_surv
    err = np.nan_to_num(out["vel_rmse"] + out["out_rmse"], nan=1.0, posinf=1.0)
    out["score"] = t_surv / duration - 0.01 * np.minimum(err, 1.0)
    return out

#: Step-averaged velocity is judged after this time [s] (the issue's 3 s): after the start, and after
#: each change of the command (a joystick schedule): a step counts when it ends more than SETTLE_TIME
#: after the start and after the last command change before its end.
SETTLE_TIME = 3.0


def heading(qpos):
    """Pelvis yaw (...,) from qpos (..., 23) [rad]."""
    w, x, y, z = qpos[..., 3], qpos[..., 4], qpos[..., 5], qpos[..., 6]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def stride_heading(yaw) -> float:
    """The heading of a stride [rad]: the circular mean of the pelvis yaw samples `yaw` over it.

    The pelvis yaws back and forth with every step (the planned gait at 1.0 m/s swings +-0.051 rad,
    from -0.051 at a left-stance step's start to +0.051 at its end), so the yaw at a step's start
    turns 1.0 m/s of forward speed into +-0.051 m/s of lateral velocity that alternates from step to
    step. The gaits' average velocity is defined in the frame in which the pelvis yaw averages to zero
    over the stride (two steps): measured on every gait of the shipped library, |mean yaw| <= 0.0013
    rad, and the planned steps' velocities in that frame are within 0.0016 m/s of the gait's command
    (the yaw at the step's start: up to 0.05 m/s; the mean of the step's two ends: 0.022 m/s at
    (1.2, 0.4)); tests/test_control.py checks it on the planned motion."""
    return float(np.angle(np.mean(np.exp(1j * np.asarray(yaw, float)))))


def step_velocities(rec, dt: float):
    """Per completed step: (t_end [s], actual average pelvis velocity (2,) in the stride's heading frame
    (stride_heading over this step and the one before it; over this step alone for the first) [m/s],
    command at the step's end (2,) [m/s]). Steps are delimited by the controller's impacts."""
    alive = np.asarray(rec.alive, bool)
    imp = np.nonzero(np.asarray(rec.impact, bool) & alive)[0]
    qpos = np.asarray(rec.qpos)
    yaw = heading(qpos)
    out = []
    for k, (a, b) in enumerate(zip(imp[:-1], imp[1:])):
        dp = qpos[b, :2] - qpos[a, :2]
        T = (b - a) * dt
        psi = stride_heading(yaw[imp[k - 1] if k > 0 else a: b])
        c, s = np.cos(psi), np.sin(psi)
        v = np.array([c * dp[0] + s * dp[1], -s * dp[0] + c * dp[1]]) / T
        out.append((float(frame_times(rec, dt)[b]), v, np.asarray(rec.command[b], float)))
    return out


def frame_times(rec, dt: float) -> np.ndarray:
    """(n,) start time of each recorded control step of a Frame recorded at every step [s]."""
    return np.arange(len(np.asarray(rec.alive))) * dt


def settled_mask(rec, t_end, dt: float) -> np.ndarray:
    """(n,) bool: whether a step ending at t_end[k] [s] ends more than SETTLE_TIME after the rollout's
    start and after the last change of rec.command before it."""
    t = frame_times(rec, dt)
    cmd = np.asarray(rec.command, float)
    change = np.r_[True, np.any(cmd[1:] != cmd[:-1], axis=-1)]  # the start counts as a change
    t_change = t[change]
    t_end = np.asarray(t_end, float)
    last = t_change[np.maximum(np.searchsorted(t_change, t_end, side="right") - 1, 0)]
    return t_end - last > SETTLE_TIME


def step_mode(v, skip: int = 3) -> dict:
    """The dominant (largest-modulus) step-to-step mode of one velocity component, from a constant-command run.

    v: (n,) step-averaged velocities, one per step (one axis). Fits the second-order return map
        v_{k+1} = a v_k + b v_{k-1} + c (-1)^k + d
    by least squares (c: the left/right alternation of a two-domain gait) after the first `skip` steps,
    and returns the larger root lambda of z^2 - a z - b: |lambda| < 1 is a decaying mode, > 1 a growing
    one; period_steps = 2 pi / arg(lambda) (None for a real root). A reduced-order estimate of the
    walking cycle's dominant Floquet multiplier per step, from one axis; meaningful only where the run is
    excited enough for the residual to be well below the oscillation (`resid` vs `amplitude`).
    """
    v = np.asarray(v, float)[skip:]
    if len(v) < 8:
        return {"eig_abs": float("nan"), "period_steps": None, "a": float("nan"), "b": float("nan"),
                "resid": float("nan"), "amplitude": float("nan"), "n": int(len(v))}
    k = np.arange(2, len(v))
    A = np.stack([v[k - 1], v[k - 2], (-1.0) ** k, np.ones(len(k))], 1)
    coef, *_ = np.linalg.lstsq(A, v[k], rcond=None)
    a, b = float(coef[0]), float(coef[1])
    roots = np.roots([1.0, -a, -b])
    lam = roots[np.argmax(np.abs(roots))]
    ang = abs(float(np.angle(lam)))
    return {"eig_abs": float(abs(lam)), "period_steps": float(2 * np.pi / ang) if ang > 1e-6 else None,
            "a": a, "b": b, "resid": float(np.std(v[k] - A @ coef)), "amplitude": float(np.std(v)), "n": int(len(v))}


def summarize(rec, dt: float, seconds: float) -> dict:
    """The `hzd walk` summary: survived, seconds_walked, velocity_error, output_rms, peak_torque, ..."""
    alive = np.asarray(rec.alive, bool)
    n_alive = int(alive.sum()) if alive.all() else int(np.argmin(alive))
    walked = n_alive * dt
    survived = bool(alive.all() and len(alive) * dt >= seconds - 1e-9)
    sl = slice(0, max(n_alive, 1))
    y = np.asarray(rec.tracking_error)[sl]
    rms = np.sqrt(np.mean(y ** 2, axis=0))
    u = np.asarray(rec.ctrl)[sl]
    steps = step_velocities(rec, dt)
    t_end = np.array([t for t, _, _ in steps])
    settled = settled_mask(rec, t_end, dt) if steps else np.zeros(0, bool)
    err_all = np.array([v - c for _, v, c in steps]).reshape(-1, 2)
    late = t_end - float(frame_times(rec, dt)[0]) > SETTLE_TIME if steps else np.zeros(0, bool)
    nan = float("nan")
    if settled.any():
        err = err_all[settled]
        verr = float(np.max(np.linalg.norm(err, axis=1)))
        verr_mean = float(np.mean(np.linalg.norm(err, axis=1)))
        verr_axes = np.max(np.abs(err), axis=0).tolist()
    else:
        verr = verr_mean = nan
        verr_axes = [nan] * 2
    verr_all = float(np.max(np.linalg.norm(err_all[late], axis=1))) if late.any() else nan
    # the step-to-step modes of a constant-command run (None when the command changes)
    cmd = np.asarray(rec.command)[sl]
    v_steps = np.array([v for _, v, _ in steps]).reshape(-1, 2)
    modes = ({ax: step_mode(v_steps[:, i]) for i, ax in enumerate("xy")}
             if len(cmd) and np.all(cmd == cmd[0]) else None)
    return {
        "survived": survived,
        "seconds_walked": float(walked),
        "seconds": float(seconds),
        "velocity_error": verr,
        "velocity_error_mean": verr_mean,
        "velocity_error_xy_max": verr_axes,
        "velocity_error_unsettled": verr_all,
        "settle_time": SETTLE_TIME,
        "n_steps_judged": int(settled.sum()),
        "n_steps": int(np.sum(np.asarray(rec.impact)[sl])),
        "output_rms": {n: float(r) for n, r in zip(spec.OUTPUT_NAMES, rms)},
        "peak_torque": {n: float(v) for n, v in zip(spec.ACTUATOR_NAMES, np.max(np.abs(u), axis=0))},
        "peak_torque_unit": "N m (motor side)",
        "pelvis_height_min": float(np.min(np.asarray(rec.qpos)[sl, 2])),
        "nan": bool(not np.all(np.isfinite(np.asarray(rec.qpos)))),
        "step_mode": modes,
        "step_velocities": [{"t": t, "v": v.tolist(), "command": c.tolist(), "judged": bool(j)}
                            for (t, v, c), j in zip(steps, settled)],
    }




__all__ = ["finalize", "summarize", "step_mode", "step_velocities", "stride_heading", "settled_mask", "heading",
           "frame_times", "SETTLE_TIME", "MIN_COT_DISTANCE"]
