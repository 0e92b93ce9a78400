"""Plots of one gait over the step: the nine outputs (actual at the nodes, desired Bézier) and the torques."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..gaitlib import bezier
from ..gaitlib.record import GaitRecord
from ..model import spec


def plot_gait(rec: GaitRecord, out_dir: str | Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..model.assets import load_model
    from ..model.outputs import Outputs
    from ..model.tree import NumpyOps, tree_from_mjmodel

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    m = load_model("flat")
    outs = Outputs(tree_from_mjmodel(m))
    T = rec.t[0, -1]
    tau_f = np.linspace(0, 1, 200)
    files = []
    fig, axes = plt.subplots(3, 3, figsize=(13, 9), sharex=True)
    for i, st in enumerate(spec.SIDES):
        ya = np.stack([outs.actual(NumpyOps, rec.qpos[i, k], st) for k in range(rec.qpos.shape[1])])
        yd = bezier.evaluate(rec.alpha[i][None], tau_f[:, None])
        t0 = i * T
        for j, ax in enumerate(axes.flat):
            ax.plot(t0 + tau_f * T, yd[:, j], "-", color=f"C{i}", label=f"desired ({st} stance)")
            ax.plot(t0 + rec.t[i], ya[:, j], "o", ms=3, color=f"C{i}", label=f"actual at nodes ({st})")
            ax.set_title(spec.OUTPUT_NAMES[j].replace("_", " "))
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Outputs over two steps, gait (vx, vy) = ({rec.vx:+.2f}, {rec.vy:+.2f}) m/s")
    fig.tight_layout()
    files.append(out_dir / "outputs.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 5, figsize=(15, 6), sharex=True)
    gear = m.actuator_gear[:, 0]
    lim = m.actuator_ctrlrange[:, 1] * gear
    for i, st in enumerate(spec.SIDES):
        for a, ax in enumerate(axes.flat):
            ax.plot(i * T + rec.t[i], rec.ctrl[i, :, a] * gear[a], "-o", ms=3, color=f"C{i}", label=f"{st} stance")
            ax.axhline(lim[a], color="k", lw=0.5, ls="--")
            ax.axhline(-lim[a], color="k", lw=0.5, ls="--")
            ax.set_title(f"{spec.ACTUATOR_NAMES[a]} [N m]")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Nominal joint torques (dashed: limits)")
    fig.tight_layout()
    files.append(out_dir / "torques.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files
