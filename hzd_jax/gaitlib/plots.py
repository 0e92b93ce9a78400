"""The paper's Fig. 4 and Fig. 5 for a built library (NumPy + matplotlib, no JAX).

Fig. 4: contours over (vx, vy) of the swing leg length [m], swing leg pitch [rad] and swing
hip roll [rad] outputs (rows) at phases tau = 0, 1/4, 1/2, 3/4, 1 of the step (columns).
Fig. 5: contours over (vx, vy) of the floating-base x and y accelerations [m/s^2] (ddq*
rows 0 and 1, MuJoCo qvel space: world frame) at the same phases.

Both are drawn for one stance domain (default 0 = left stance). Values come from the
library's Bézier coefficients (alpha, ddq) evaluated at tau; unsolved gaits are blank. A
library with a single value on one speed axis gets line plots against the other speed.

fig_certificates.png (grids with two speed axes): maps over (vx, vy) of the smoothness deviation
(hzd_jax.gaitlib.smoothness, outliers circled) and of every certificate the file carries
(hzd gaits certify: closed-loop velocity error, output RMS, peak torque, spectral radius, the
inverse-dynamics residuals); gaits that did not walk are crossed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model import spec
from . import bezier
from .record import load_library_arrays

TAUS = (0.0, 0.25, 0.5, 0.75, 1.0)
FIG4_OUTPUTS = ("swing_leg_length", "swing_leg_pitch", "swing_hip_roll")
FIG4_UNITS = {"swing_leg_length": "m", "swing_leg_pitch": "rad", "swing_hip_roll": "rad"}
FIG5_ROWS = (("base x acceleration", 0), ("base y acceleration", 1))


def contour_data(arrays: dict, field: str, row: int, domain: int, taus=TAUS) -> np.ndarray:
    """(len(taus), n_vx, n_vy) values of coefficient row `row` of `field` (…, 2, k, 7) at each tau;
    NaN where the gait is not solved."""
    coef = np.asarray(arrays[field], float)[:, :, domain, row, :]  # (n_vx, n_vy, 7)
    z = np.stack([bezier.evaluate(coef, t) for t in taus], 0)
    z[:, ~np.asarray(arrays["solved"], bool)] = np.nan
    return z


def _grid_figure(rows, vx, vy, taus, title, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), len(taus), figsize=(3.0 * len(taus), 2.6 * len(rows)),
                             sharex=True, sharey=True, squeeze=False, constrained_layout=True)
    X, Y = np.meshgrid(vx, vy, indexing="ij")
    for r, (label, z) in enumerate(rows):
        finite = z[np.isfinite(z)]
        lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        levels = np.linspace(lo, hi if hi > lo else lo + 1e-9, 15)
        for c, tau in enumerate(taus):
            ax = axes[r, c]
            cs = ax.contourf(X, Y, np.ma.masked_invalid(z[c]), levels=levels, cmap="viridis")
            ax.contour(X, Y, np.ma.masked_invalid(z[c]), levels=levels[::2], colors="k", linewidths=0.3)
            if r == 0:
                ax.set_title(f"tau = {tau:g}")
            if r == len(rows) - 1:
                ax.set_xlabel("vx [m/s]")
            if c == 0:
                ax.set_ylabel(f"{label}\nvy [m/s]")
        fig.colorbar(cs, ax=axes[r, :].tolist(), shrink=0.9, label=label)
    fig.suptitle(title)
    return _save(fig, path)


def _save(fig, path) -> Path:
    """Write the figure atomically (a partial PNG never replaces a finished one) and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.part{path.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def _line_figure(rows, speed, speed_name, taus, title, path):
    """A library with one speed axis of length 1: each output against the other speed, one line per tau."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 1, figsize=(6.0, 2.4 * len(rows)), sharex=True, squeeze=False,
                             constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0, 1, len(taus)))
    for r, (label, z) in enumerate(rows):
        ax = axes[r, 0]
        for c, tau in enumerate(taus):
            ax.plot(speed, z[c], "o-", color=colors[c], label=f"tau = {tau:g}")
        ax.set_ylabel(label)
        if r == 0:
            ax.legend(fontsize=7, ncol=len(taus))
    axes[-1, 0].set_xlabel(f"{speed_name} [m/s]")
    fig.suptitle(title)
    return _save(fig, path)


#: Certificate maps of fig_certificates.png: (array, title).
CERT_PANELS = (("cert_velocity_error", "velocity error [m/s]"),
               ("cert_spectral_radius_fixed_timing", "stride-map radius, fixed timing (trusted)"),
               ("cert_decay_rate", "decay rate per stride (oracle)"),
               ("cert_output_rms", "output tracking RMS"), ("cert_tau_peak", "peak joint torque [N m]"),
               ("stat_dynamics_residual_mujoco", "mj_inverse residual (nodes)"),
               ("cert_id_residual_coef", "mj_inverse residual (coefficients)"))


def plot_certificates(arrays: dict, path) -> Path:
    """The smoothness and certificate maps of a library's arrays (two speed axes) into path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .record import COEF_FIELDS
    from .smoothness import smoothness

    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    solved = np.asarray(arrays["solved"], bool)
    cls = np.broadcast_to((np.abs(vy) < 1e-9)[None, :], solved.shape)
    sm = smoothness({k: arrays[k] for k in COEF_FIELDS}, solved, arrays.get("stat_objective"), cls)
    panels = [("smoothness deviation [neighbour steps]", sm["deviation"])]
    trusted = np.asarray(arrays.get("cert_stability_valid", np.ones(solved.shape)), float) == 1
    panels += [(t, np.where(solved & (trusted | (not k.startswith("cert_spectral"))), np.asarray(arrays[k], float), np.nan))
               for k, t in CERT_PANELS if k in arrays and np.isfinite(np.asarray(arrays[k], float)).any()]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4), squeeze=False, constrained_layout=True)
    X, Y = np.meshgrid(vx, vy, indexing="ij")
    fell = solved & ("cert_survived" in arrays) & (np.nan_to_num(np.asarray(arrays.get("cert_survived", np.ones_like(X)),
                                                                              float), nan=1.0) < 0.5)
    for ax, (title, z) in zip(axes[0], panels):
        pc = ax.pcolormesh(X, Y, np.ma.masked_invalid(z), shading="nearest", cmap="viridis")
        fig.colorbar(pc, ax=ax, shrink=0.85)
        if title.startswith("smoothness"):
            for i, j in sm["outliers"]:
                ax.plot(vx[i], vy[j], "o", mfc="none", mec="r", ms=9)
        if fell.any():
            ax.plot(X[fell], Y[fell], "rx")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("vx [m/s]")
    axes[0, 0].set_ylabel("vy [m/s]")
    fig.suptitle("gait certificates")
    return _save(fig, path)


def plot_library(library: str | Path, out_dir: str | Path, domain: int = 0, taus=TAUS,
                 model_hash: str | None = None) -> dict:
    """Write fig4_outputs.png and fig5_base_acceleration.png (and their data, figures_data.npz)
    for a library file into out_dir; returns {files, solved, count, ranges}."""
    library = Path(library)
    arrays, meta = load_library_arrays(library, model_hash)
    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    if len(vx) < 2 and len(vy) < 2:
        raise ValueError(f"{library}: the plots need at least 2 speeds on one axis; the grid has "
                         f"{len(vx)} vx and {len(vy)} vy values")
    solved = np.asarray(arrays["solved"], bool)
    if not solved.any():
        raise ValueError(f"{library}: no solved gait to plot")
    if domain not in (0, 1):
        raise ValueError(f"domain: expected 0 (left stance) or 1 (right stance), got {domain!r}")
    side = ("left", "right")[domain]
    out_dir = Path(out_dir)
    f4 = [(f"{n} [{FIG4_UNITS[n]}]", contour_data(arrays, "alpha", spec.OUTPUT_NAMES.index(n), domain, taus))
          for n in FIG4_OUTPUTS]
    f5 = [(f"{n} [m/s^2]", contour_data(arrays, "ddq", k, domain, taus)) for n, k in FIG5_ROWS]
    t4 = f"Fig. 4: swing-leg outputs over the step ({side} stance)"
    t5 = f"Fig. 5: floating-base accelerations ({side} stance)"
    if len(vx) > 1 and len(vy) > 1:
        p4 = _grid_figure(f4, vx, vy, taus, t4, out_dir / "fig4_outputs.png")
        p5 = _grid_figure(f5, vx, vy, taus, t5, out_dir / "fig5_base_acceleration.png")
    else:  # one row or column of speeds: lines instead of contours
        speed, name, sq = (vx, "vx", lambda z: z[:, :, 0]) if len(vy) == 1 else (vy, "vy", lambda z: z[:, 0, :])
        p4 = _line_figure([(lb, sq(z)) for lb, z in f4], speed, name, taus, t4, out_dir / "fig4_outputs.png")
        p5 = _line_figure([(lb, sq(z)) for lb, z in f5], speed, name, taus, t5,
                          out_dir / "fig5_base_acceleration.png")
    files = [str(p4), str(p5)]
    if len(vx) > 1 and len(vy) > 1:
        files.append(str(plot_certificates(arrays, out_dir / "fig_certificates.png")))
    data = {"vx": vx, "vy": vy, "tau": np.asarray(taus, float)}
    data.update({n: z for n, (_, z) in zip(FIG4_OUTPUTS, f4)})
    data.update({("base_x_acceleration", "base_y_acceleration")[i]: z for i, (_, z) in enumerate(f5)})
    from .record import atomic_savez

    pd = atomic_savez(out_dir / "figures_data.npz", data)
    ranges = {k: [float(np.nanmin(v)), float(np.nanmax(v))] for k, v in data.items() if k not in ("vx", "vy", "tau")}
    return {"library": str(library), "files": files + [str(pd)], "solved": int(solved.sum()),
            "count": int(solved.size), "domain": side, "tau": list(map(float, taus)), "ranges": ranges}
