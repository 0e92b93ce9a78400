"""Plots of one walking rollout in the style of the paper's Fig. 6 and Fig. 7 (matplotlib, headless).

fig6_phase_portraits.png: left knee and left hip pitch, angle vs rate (limit cycles).
fig7_tracking.png: commanded vs actual velocity (x, y), swing leg length and swing leg
pitch (desired vs actual), feedforward vs total torque at the left knee and left hip roll
(joint side, N m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model import spec
from .metrics import step_velocities


def walk_plots(rec, controller, out_dir: str | Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    alive = np.asarray(rec.alive, bool)
    n = int(alive.sum()) if alive.all() else max(int(np.argmin(alive)), 1)
    t = np.asarray(rec.t)[:n]
    qpos, qvel = np.asarray(rec.qpos)[:n], np.asarray(rec.qvel)[:n]
    info = rec.info
    files = []

    # ---- Fig. 6
    fig, axs = plt.subplots(1, 2, figsize=(9, 4))
    for ax, j in zip(axs, ("knee", "hip_pitch")):
        ax.plot(qpos[:, spec.qpos_index("left", j)], qvel[:, spec.qvel_index("left", j)], lw=0.6)
        ax.set_xlabel(f"left {j} [rad]")
        ax.set_ylabel(f"left {j} rate [rad/s]")
        ax.set_title(f"left {j}")
    fig.tight_layout()
    p = out / "fig6_phase_portraits.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    files.append(str(p))

    # ---- Fig. 7
    fig, axs = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    steps = step_velocities(rec, controller.control_dt)
    cmd = np.asarray(rec.command)[:n]
    vlast = np.asarray(info.v_last)[:n]
    for c, name in enumerate(("x", "y")):
        ax = axs[0, c]
        ax.plot(t, qvel[:, c], lw=0.4, color="0.7", label="pelvis velocity")
        ax.plot(t, cmd[:, c], "k--", lw=1, label="command $v^d$")
        ax.plot(t, vlast[:, c], lw=1, label=r"gait velocity $\bar v_{k-1}$")
        if steps:
            ax.plot([s[0] for s in steps], [s[1][c] for s in steps], "o", ms=3, label="step average (actual)")
        ax.set_ylabel(f"v_{name} [m/s]")
        ax.legend(fontsize=7)
    ya, yd = np.asarray(info.ya)[:n], np.asarray(info.yd)[:n]
    for c, (k, unit) in enumerate(((4, "m"), (5, "rad"))):
        ax = axs[1, c]
        ax.plot(t, yd[:, k], "k--", lw=0.8, label="desired")
        ax.plot(t, ya[:, k], lw=0.8, label="actual")
        ax.set_ylabel(f"{spec.OUTPUT_NAMES[k]} [{unit}]")
        ax.legend(fontsize=7)
    gear = np.asarray(controller.nominal.gear)
    uff, u = np.asarray(info.u_ff)[:n], np.asarray(rec.ctrl)[:n]
    for c, j in enumerate(("knee", "hip_roll")):
        a = spec.ACTUATOR_NAMES.index(f"left_{j}")
        ax = axs[2, c]
        ax.plot(t, gear[a] * u[:, a], lw=0.6, label="total (applied)")
        ax.plot(t, gear[a] * uff[:, a], lw=0.6, label="feedforward eq. 20")
        ax.set_ylabel(f"left {j} torque [N m]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    p = out / "fig7_tracking.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    files.append(str(p))
    return files


__all__ = ["walk_plots"]
