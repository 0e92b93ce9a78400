"""From the scan's running sums (rollout.Metrics) to the per-rollout results columns (NumPy)."""

from __future__ import annotations

import numpy as np

from ..model import spec
from .rollout import CAUSES, CONTROL_DT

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
    assert n.shape == alive.shape and CONTROL_DT > 0
    return out
