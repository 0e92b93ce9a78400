"""The sweep report: PNGs and one self-contained HTML page (images embedded as base64).

    page = make_report("runs/smoke")      # RUN_DIR/report/index.html and RUN_DIR/report/*.png

Figures: survival over (vx, vy) and along each swept axis (2-D map over the first
two grid axes), the one-factor-at-a-time robustness envelope (figure and table) of a
config with `factors`, velocity tracking of the worst / median / best rollouts (paper
Fig. 7-like), phase portraits of the left knee and hip pitch (Fig. 6-like),
torque distributions against the motor limits, metric histograms, a table of the
worst cases, the renderings (GIF and tiles, Fig. 8-like) when present, and the
run's provenance (resolved config, code version, model and library hashes).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from ..model import spec
from .config import PARAMS
from .sweep import read_table, table_path

WHICH = ("worst", "median", "best")
COLORS = {"worst": "tab:red", "median": "tab:blue", "best": "tab:green"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    tmp = path.with_name(f".{path.stem}.part.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    _plt().close(fig)
    return path


def panel_grid(n: int, cols: int = 3):
    """(fig, the first n axes) of a grid of survival panels, up to `cols` per row; the unused ones hidden."""
    plt = _plt()
    cols = min(n, cols)
    rows = int(np.ceil(n / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for ax in list(axs.flat)[n:]:
        ax.axis("off")
    return fig, list(axs.flat)[:n]


def survival_panel(ax, xlabel: str) -> None:
    """The common look of a survival-rate panel."""
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("survival rate")
    ax.grid(alpha=0.3)


def save_panels(fig, title: str, path: Path) -> Path:
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def axis_groups(x: np.ndarray, max_levels: int = 10, n_bins: int = 8) -> list[tuple[object, np.ndarray]]:
    """The rollouts grouped along one swept axis: [(value, mask)], value the level (str or float) for a
    text axis or one with at most max_levels distinct values, else (lo, hi) of n_bins quantile bins
    (empty bins left out; each bin [lo, hi), the last one closed)."""
    if x.dtype.kind in "OUS":
        return [(str(v), x == v) for v in sorted(set(x.tolist()))]
    levels = np.unique(x)
    if len(levels) <= max_levels:
        return [(v, x == v) for v in levels]
    edges = np.unique(np.quantile(x, np.linspace(0, 1, n_bins + 1)))
    b = np.clip(np.digitize(x, edges[1:-1]), 0, len(edges) - 2)
    return [((edges[i], edges[i + 1]), b == i) for i in range(len(edges) - 1) if (b == i).any()]


def _binned(x: np.ndarray, y: np.ndarray, max_levels: int = 10):
    """(labels, centers, mean y, count) of y over the distinct values of x, or 8 quantile bins."""
    groups = axis_groups(x, max_levels)
    if x.dtype.kind in "OUS":
        centers = np.arange(len(groups))
        labels = [v for v, _ in groups]
    else:
        centers = np.array([0.5 * (v[0] + v[1]) if isinstance(v, tuple) else v for v, _ in groups])
        labels = [f"{c:.3g}" for c in centers]
    return labels, centers, np.array([y[g].mean() for _, g in groups]), np.array([g.sum() for _, g in groups])


def fig_survival_vxvy(t: dict, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4))
    vx, vy, s = t["command.vx"].astype(float), t["command.vy"].astype(float), t["survived"].astype(float)
    pts = sorted(set(zip(vx.tolist(), vy.tolist())))
    rate = np.array([s[(vx == a) & (vy == b)].mean() for a, b in pts])
    cnt = np.array([((vx == a) & (vy == b)).sum() for a, b in pts])
    sc = ax.scatter([p[0] for p in pts], [p[1] for p in pts], c=rate, s=80 + 400 * cnt / cnt.max(),
                    cmap="RdYlGn", vmin=0, vmax=1, edgecolors="k")
    for (a, b), r, n in zip(pts, rate, cnt):
        ax.annotate(f"{r:.0%} of {n}", (a, b), textcoords="offset points", xytext=(0, 12), ha="center", fontsize=8)
    fig.colorbar(sc, ax=ax, label="survival rate")
    ax.set_xlabel("commanded $v_x$ [m/s]")
    ax.set_ylabel("commanded $v_y$ [m/s]")
    ax.set_title("survival over the commanded speed")
    ax.margins(0.3)
    return _save(fig, path)


def factor_rows(t: dict, axis: str) -> np.ndarray:
    """Rows that tell about `axis`: all of them, or for a one-factor-at-a-time factor only the rows that
    vary it and the nominal ones (the other factors' rows hold it at base and would dilute it)."""
    if "factor" not in t:
        return np.ones(len(t["rollout"]), bool)
    f = t["factor"].astype(str)
    return (f == axis) | (f == "nominal") if axis in set(f.tolist()) else np.ones(len(f), bool)


ENVELOPE_SURVIVAL = 0.9  # a factor value is tolerated when at least this share of its rollouts survive


def envelope(t: dict, factors: list[str], threshold: float = ENVELOPE_SURVIVAL) -> list[dict]:
    """The one-factor-at-a-time robustness envelope: per factor, its base value (that of the nominal
    rows), the tolerated range ([lo, hi]: the widest run of values around base, each with survival >=
    threshold; None where base itself falls short; for a text factor such as terrain.kind, the list of
    levels with survival >= threshold) and per value: rollouts, survival, median velocity RMSE and
    peak torque of the survivors, and the most common failure cause."""
    f = t["factor"].astype(str)
    nominal = f == "nominal"
    out = []
    for k in factors:
        x = t[k]
        base = x[nominal][0].item() if nominal.any() else None
        rows = factor_rows(t, k)
        levels = sorted(set(x[rows].tolist()), key=lambda v: (isinstance(v, str), v))
        per = []
        for v in levels:
            sel = rows & (x == v)
            alive = sel & t["survived"].astype(bool)
            dead = sel & ~t["survived"].astype(bool)
            causes, counts = np.unique(t["cause"][dead], return_counts=True) if dead.any() else ((), ())
            per.append({"value": v, "rollouts": int(sel.sum()), "survival": float(t["survived"][sel].mean()),
                        "vel_rmse": float(np.median(t["vel_rmse"][alive])) if alive.any() else None,
                        "tau_peak": float(np.median(t["tau_peak"][alive])) if alive.any() else None,
                        "cause": str(causes[int(np.argmax(counts))]) if len(counts) else ""})
        ok = [r["survival"] >= threshold for r in per]
        i = next((j for j, r in enumerate(per) if r["value"] == base), None)
        lo = hi = None
        if isinstance(base, str):
            out.append({"factor": k, "unit": PARAMS[k].unit, "base": base, "values": per,
                        "tolerated": [r["value"] for r, good in zip(per, ok) if good]})
            continue
        if i is not None and ok[i]:
            a = b = i
            while a > 0 and ok[a - 1]:
                a -= 1
            while b < len(per) - 1 and ok[b + 1]:
                b += 1
            lo, hi = per[a]["value"], per[b]["value"]
        out.append({"factor": k, "unit": PARAMS[k].unit, "base": base, "tolerated": None if lo is None else [lo, hi],
                    "values": per})
    return out


def envelope_x(e: dict) -> tuple[list, np.ndarray]:
    """An envelope entry's values and their x positions (0, 1, ... for a text factor)."""
    vals = [r["value"] for r in e["values"]]
    return vals, (np.arange(len(vals)) if any(isinstance(v, str) for v in vals) else np.asarray(vals, float))


def fig_envelope(env: list[dict], path: Path, threshold: float = ENVELOPE_SURVIVAL) -> Path | None:
    if not env:
        return None
    fig, axes = panel_grid(len(env))
    for e, ax in zip(env, axes):
        vals, xs = envelope_x(e)
        surv = [r["survival"] for r in e["values"]]
        ax.plot(xs, surv, "o-")
        if e["base"] in vals:
            j = vals.index(e["base"])
            ax.plot([xs[j]], [surv[j]], "s", color="k", label="nominal")
            ax.legend(fontsize=7, loc="lower left")
        if e["tolerated"] and not isinstance(e["base"], str):
            lo, hi = (xs[vals.index(v)] for v in e["tolerated"])
            ax.axvspan(lo, hi, color="tab:green", alpha=0.15)
        ax.axhline(threshold, color="gray", lw=0.8, ls="--")
        if xs.dtype.kind == "i":
            ax.set_xticks(xs, [str(v) for v in vals], fontsize=8)
        survival_panel(ax, f"{e['factor']} [{e['unit']}]")
    return save_panels(fig, f"robustness envelope, one factor at a time (shaded: survival >= {threshold:.0%})", path)


def factors_of(t: dict) -> list[str]:
    """The one-factor-at-a-time factors of a result table, in the order its rows vary them."""
    return [f for f in dict.fromkeys(t["factor"].astype(str).tolist()) if f != "nominal"]


def tolerated_text(e: dict) -> str:
    """An envelope entry's tolerated range as text: 'lo .. hi', the levels of a text factor, or 'none'."""
    tol = e["tolerated"]
    if not tol:
        return "none"
    if isinstance(e["base"], str):
        return ", ".join(tol)
    return f"{_fmt(tol[0])} .. {_fmt(tol[1])}"


def fig_survival_axes(t: dict, axes: list[str], path: Path) -> Path | None:
    if not axes:
        return None
    fig, panels = panel_grid(len(axes))
    s = t["survived"].astype(float)
    for a, ax in zip(axes, panels):
        rows = factor_rows(t, a)
        labels, c, mean, cnt = _binned(t[a][rows], s[rows])
        ax.plot(np.arange(len(c)), mean, "o-")
        ax.set_xticks(np.arange(len(c)), labels, rotation=45 if len(c) > 5 else 0, fontsize=8)
        survival_panel(ax, f"{a} [{PARAMS[a].unit}]")
    return save_panels(fig, "survival along each swept axis (random axes: 8 quantile bins)", path)


def fig_survival_map(t: dict, a: str, b: str, path: Path) -> Path:
    plt = _plt()
    la, ca, _, _ = _binned(t[a], t["survived"].astype(float))
    lb, cb, _, _ = _binned(t[b], t["survived"].astype(float))
    xa, xb = t[a], t[b]
    grid = np.full((len(lb), len(la)), np.nan)
    for i, va in enumerate(ca):
        for j, vb in enumerate(cb):
            sel = (xa == va) & (xb == vb) if xa.dtype.kind not in "OUS" else (xa == la[i]) & (xb == lb[j])
            if sel.any():
                grid[j, i] = t["survived"][sel].mean()
    fig, ax = plt.subplots(figsize=(5, 4))
    im = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(len(la)):
        for j in range(len(lb)):
            if np.isfinite(grid[j, i]):
                ax.text(i, j, f"{grid[j, i]:.0%}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(la)), la)
    ax.set_yticks(range(len(lb)), lb)
    ax.set_xlabel(f"{a} [{PARAMS[a].unit}]")
    ax.set_ylabel(f"{b} [{PARAMS[b].unit}]")
    fig.colorbar(im, ax=ax, label="survival rate")
    ax.set_title("survival map")
    return _save(fig, path)


def fig_velocity(traj: dict, dt: float, path: Path, fail_times: dict | None = None) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(7.5, 6.5), sharex=True)
    for w, tr in traj.items():
        tt = np.arange(len(tr["qpos"])) * dt + dt
        for k, ax in enumerate(axs[:2]):
            ax.plot(tt, tr["qvel"][:, k], color=COLORS[w], label=f"{w} (rollout {int(tr['rollout'])})")
            ax.plot(tt, tr["command"][:, k], color=COLORS[w], ls="--", lw=1)
        axs[2].plot(tt, np.sqrt(np.mean(tr["tracking_error"] ** 2, axis=1)), color=COLORS[w])
        if tr["push"].any():
            on = tt[tr["push"].astype(bool)]
            for ax in axs:
                ax.axvspan(on.min() - dt, on.max(), color=COLORS[w], alpha=0.08)
        ft = (fail_times or {}).get(w, np.nan)
        if np.isfinite(ft):
            for ax in axs:
                ax.axvline(ft, color=COLORS[w], ls=":", lw=1.5)
    axs[0].set_ylabel("pelvis $v_x$ [m/s]")
    axs[1].set_ylabel("pelvis $v_y$ [m/s]")
    axs[2].set_ylabel("output error RMS")
    axs[2].set_xlabel("time [s]")
    axs[0].legend(fontsize=8)
    axs[0].set_title("velocity tracking (dashed: command; shaded: push; dotted: failure)")
    for ax in axs:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def fig_phase(traj: dict, path: Path, dt: float = 0.02, fail_times: dict | None = None) -> Path:
    """Left knee and hip pitch (q, qdot) of the chosen rollouts, up to their failure."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.8))
    for ax, j in zip(axs, ("knee", "hip_pitch")):
        qi, vi = spec.qpos_index("left", j), spec.qvel_index("left", j)
        for w, tr in traj.items():
            ft = (fail_times or {}).get(w, np.nan)
            n = len(tr["qpos"]) if not np.isfinite(ft) else max(1, int(ft / dt))
            ax.plot(tr["qpos"][:n, qi], tr["qvel"][:n, vi], color=COLORS[w], lw=1,
                    label=w + ("" if n == len(tr["qpos"]) else f" (to failure at {ft:.2f} s)"))
        ax.set_xlabel(f"left {j} [rad]")
        ax.set_ylabel(f"left {j} velocity [rad/s]")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.suptitle("phase portraits")
    fig.tight_layout()
    return _save(fig, path)


def fig_torques(t: dict, limits: np.ndarray, path: Path) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.8))
    names = spec.ACTUATOR_NAMES
    rms = [t[f"tau_rms_{a}"][np.isfinite(t[f"tau_rms_{a}"])] for a in names]
    peak = [t[f"tau_peak_{a}"][np.isfinite(t[f"tau_peak_{a}"])] / lim for a, lim in zip(names, limits)]
    axs[0].boxplot(rms, tick_labels=[n.replace("_", "\n", 1) for n in names])
    axs[0].set_ylabel("joint torque RMS [N m]")
    axs[1].boxplot(peak, tick_labels=[n.replace("_", "\n", 1) for n in names])
    axs[1].axhline(1.0, color="r", lw=1)
    axs[1].set_ylabel("peak |torque| / limit")
    for ax in axs:
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("torque distributions over rollouts (joint side)")
    fig.tight_layout()
    return _save(fig, path)


def fig_hist(t: dict, path: Path) -> Path:
    plt = _plt()
    keys = [("vel_rmse", "velocity RMSE [m/s]"), ("out_rmse", "output RMSE"), ("slip", "foot slip [m]"),
            ("t_survived", "time survived [s]")]
    fig, axs = plt.subplots(1, 4, figsize=(13, 3))
    for ax, (k, lab) in zip(axs, keys):
        v = t[k][np.isfinite(t[k])]
        ax.hist(v, bins=20)
        ax.set_xlabel(lab)
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("rollouts")
    fig.tight_layout()
    return _save(fig, path)


def _img(path: Path | None, alt: str) -> str:
    if path is None or not Path(path).exists():
        return ""
    mime = "image/gif" if str(path).endswith(".gif") else "image/png"
    b64 = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<figure><img alt="{html.escape(alt)}" src="data:{mime};base64,{b64}"/><figcaption>{html.escape(alt)}</figcaption></figure>'


def _table(rows: list[dict]) -> str:
    if not rows:
        return ""
    head = "".join(f"<th>{html.escape(k)}</th>" for k in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r.values()) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "nan" if not np.isfinite(v) else f"{v:.4g}"
    return str(v)


def make_report(run_dir: str | Path, render: bool = True) -> dict:
    """Write RUN_DIR/report/index.html (self-contained) and its PNGs; returns a summary."""
    from .rundir import check_finished

    run_dir = check_finished(run_dir)  # a half-written run: how far it got and that --resume finishes it
    res = table_path(run_dir / "results")
    t = read_table(res)
    cfg = json.loads((run_dir / "config.json").read_text())
    meta = json.loads((run_dir / "run.json").read_text()) if (run_dir / "run.json").exists() else {}
    out = run_dir / "report"
    out.mkdir(exist_ok=True)
    factors = list(cfg.get("factors") or {})
    axes = list(cfg.get("grid", {})) + factors + list((cfg.get("random") or {}).get("axes", {}))
    figs: list[tuple[Path | None, str]] = []
    figs.append((fig_survival_vxvy(t, out / "survival_vxvy.png"), "survival over the commanded (vx, vy)"))
    env = envelope(t, factors) if factors else []
    figs.append((fig_envelope(env, out / "envelope.png"), "robustness envelope: survival against each factor, the others at base"))
    figs.append((fig_survival_axes(t, axes, out / "survival_axes.png"), "survival along each swept axis"))
    grid_axes = list(cfg.get("grid", {}))
    if len(grid_axes) >= 2:
        a, b = grid_axes[:2]
        figs.append((fig_survival_map(t, a, b, out / "survival_map.png"), f"survival over {a} x {b}"))
    traj = {}
    tpath = run_dir / "trajectories.npz"
    if tpath.exists():
        z = np.load(tpath)
        traj = {w: {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(w + "/")} for w in WHICH}
        dt = 1.0 / cfg["record_hz"]
        rid = {int(r): i for i, r in enumerate(t["rollout"])}
        fails = {w: float(t["fail_time"][rid[int(tr["rollout"])]]) for w, tr in traj.items()}
        figs.append((fig_velocity(traj, dt, out / "velocity_tracking.png", fails),
                     "velocity and output tracking (Fig. 7-like)"))
        figs.append((fig_phase(traj, out / "phase_portraits.png", dt, fails),
                     "phase portraits of the left knee and hip pitch up to failure (Fig. 6-like)"))
    from ..model import assets

    m = assets.load_model("flat")
    limits = m.actuator_ctrlrange[:, 1] * m.actuator_gear[:, 0]
    figs.append((fig_torques(t, limits, out / "torques.png"), "torque distributions (joint side; limit = nominal motor limit x gear)"))
    figs.append((fig_hist(t, out / "metrics.png"), "metric distributions"))
    # renderings
    videos, render_error = [], None
    if render and traj:
        from .render import RenderError, render_rollout

        for w in ("worst", "best"):
            try:
                videos.append(render_rollout(run_dir, w))
            except RenderError as e:
                render_error = str(e)
                break
    for w in WHICH:
        for suffix, what in ((".gif", "video"), ("_tiles.png", "tiles")):
            p = run_dir / "render" / f"{w}{suffix}"
            if p.exists():
                figs.append((p, f"{w} rollout ({what})"))
    # worst cases
    order = np.argsort(t["score"], kind="stable")[:10]
    cols = ["rollout", "cause", "fail_time", "score", "vel_rmse", "out_rmse", "tau_peak", "slip"] + (["factor"] if factors else []) + axes
    worst = [{c: (t[c][i].item() if hasattr(t[c][i], "item") else t[c][i]) for c in cols} for i in order]
    surv = float(np.mean(t["survived"]))
    causes = {k: int(v) for k, v in zip(*np.unique(t["cause"], return_counts=True))}
    summary_rows = [{"rollouts": len(t["rollout"]), "survival rate": f"{surv:.1%}", "causes": causes,
                     "NaN rollouts": int(np.sum(t["nan"])),
                     "median vel RMSE [m/s]": float(np.nanmedian(t["vel_rmse"])),
                     "median output RMSE": float(np.nanmedian(t["out_rmse"])),
                     "median torque RMS [N m]": float(np.nanmedian(t["tau_rms"]))}]
    prov = {k: meta.get(k) for k in ("code_version", "model_hash", "library_hash", "controller", "date", "env")}
    css = ("body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}img{max-width:100%}"
           "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}"
           "figure{margin:1em 0}pre{background:#f6f6f6;padding:.5em;font-size:11px;overflow-x:auto}")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(cfg['name'])}</title>"
             f"<style>{css}</style></head><body>",
             f"<h1>Sweep report: {html.escape(cfg['name'])}</h1>", _table(summary_rows)]
    if render_error:
        parts.append(f"<p><b>No video:</b> {html.escape(render_error)}</p>")
    if env:
        parts += [f"<h2>Robustness envelope (one factor at a time; tolerated: survival &gt;= {ENVELOPE_SURVIVAL:.0%})</h2>",
                  _table([{"factor": e["factor"], "unit": e["unit"], "base": e["base"],
                           "tolerated": tolerated_text(e),
                           "survival by value": ", ".join(f"{_fmt(r['value'])}: {r['survival']:.0%}" for r in e["values"])}
                          for e in env])]
    parts += [_img(p, c) for p, c in figs]
    parts += ["<h2>Worst cases</h2>", _table(worst),
              "<h2>Provenance</h2>", f"<pre>{html.escape(json.dumps(prov, indent=1, default=str))}</pre>",
              "<h2>Resolved config</h2>", f"<pre>{html.escape(json.dumps(cfg, indent=1))}</pre>", "</body></html>"]
    page = out / "index.html"
    tmp = page.with_name(".index.html.part")
    tmp.write_text("\n".join(parts))
    tmp.replace(page)
    return {"report": str(page), "pngs": sorted(str(p) for p, _ in figs if p is not None and str(p).endswith(".png")),
            "videos": [v["gif"] for v in videos], "render_error": render_error, "rollouts": int(len(t["rollout"])),
            "survival_rate": surv, "envelope": env, "bytes": page.stat().st_size}
