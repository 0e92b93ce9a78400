"""The report of a tuning run: learning curves, parameter trajectories, start vs best (report.html + PNGs)."""

from __future__ import annotations

import html
import io
import json
from pathlib import Path

import numpy as np


def _save_png(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    from ..lab.sweep import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _envelope_section(env_dir: Path) -> str:
    """The start-vs-best envelope section (from envelope/compare.json, hzd_jax.tune.lab_eval.run_envelope);
    '' before the envelope has been swept."""
    from ..lab.report import ENVELOPE_SURVIVAL, tolerated_text

    path = env_dir / "compare.json"
    if not path.exists():
        return ""
    cmp = json.loads(path.read_text())
    p = cmp["paired"]["best"]
    start, best = cmp["envelopes"]["start"], cmp["envelopes"]["best"]
    rows = []
    for es, eb in zip(start, best):
        cells = ", ".join(f"{a['value']}: {a['survival']:.0%} / {b['survival']:.0%}" for a, b in zip(es["values"], eb["values"]))
        rows.append(f"<tr><td>{html.escape(es['factor'])} [{html.escape(es['unit'])}]</td>"
                    f"<td>{html.escape(tolerated_text(es))}</td><td>{html.escape(tolerated_text(eb))}</td>"
                    f"<td style='text-align:left'>{html.escape(cells)}</td></tr>")
    fig = Path(cmp["figure"]).name if cmp.get("figure") else None
    img = f'<p><img src="envelope/{fig}" width="100%"></p>' if fig else ""
    return (f"<h2>Start vs best on the envelope (one factor at a time)</h2>"
            f"<p>{p['rollouts']} paired rollouts: survival {p['survival'][0]:.1%} (start) / {p['survival'][1]:.1%} (best); "
            f"only the start survives {p['only_a']}, only the best {p['only_b']}. Tolerated: survival &gt;= "
            f"{ENVELOPE_SURVIVAL:.0%} at every value from nominal out.</p>"
            "<table><tr><th>factor</th><th>tolerated, start</th><th>tolerated, best</th><th>survival per value (start / best)</th></tr>"
            + "".join(rows) + f"</table>{img}")


def make_report(out_dir: str | Path) -> dict[str, Path]:
    """Write report.html, learning_curves.png and params.png of a tune directory; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import yaml
    from matplotlib.ticker import FuncFormatter

    from ..lab.sweep import atomic_write_bytes
    from ..lab.sweep import table_path
    from .tuner import read_log

    out_dir = Path(out_dir)
    log = read_log(table_path(out_dir / "log"))
    cfg = yaml.safe_load((out_dir / "config.yaml").read_text())
    best = json.loads((out_dir / "best_params.json").read_text())
    it = log["iteration"]
    val = ~np.isnan(log["val_objective"])
    names = list(cfg["params"])
    best_it = best["meta"]["iteration"]

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, key, label in ((axes[0], "objective", "objective (fitness)"), (axes[1], "survival", "survival")):
        ax.plot(it, log[f"train_{key}"], "-", color="0.5", label="training draws (mean)")
        ax.plot(it[val], log[f"val_{key}"][val], "o-", color="C0", label="validation draws")
        ax.axvline(best_it, color="C3", ls=":", label=f"best (iteration {best_it})")
        ax.set_xlabel("iteration")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{cfg['name']}: learning curves")
    fig.tight_layout()
    curves = _save_png(fig, out_dir / "learning_curves.png")

    n = len(names)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.0 * rows), squeeze=False)
    for i, name in enumerate(names):
        ax, p = axes[i // cols, i % cols], cfg["params"][name]
        ax.plot(it, log[f"param.{name}"], "-", color="C0")
        ax.axhline(p["low"], color="0.6", ls="--")
        ax.axhline(p["high"], color="0.6", ls="--")
        ax.axvline(best_it, color="C3", ls=":")
        if p["scale"] == "log":
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    for j in range(n, rows * cols):
        axes[j // cols, j % cols].set_visible(False)
    fig.suptitle(f"{cfg['name']}: parameters (dashed: bounds, dotted: best)")
    fig.tight_layout()
    traj = _save_png(fig, out_dir / "params.png")

    first = {k: float(log[k][0]) for k in ("val_objective", "val_survival", "val_time_frac")}
    bv = best["meta"]["validation"]
    trs = "".join(f"<tr><td>{html.escape(nm)}</td><td>{log[f'param.{nm}'][0]:.4g}</td>"
                  f"<td>{best['params'][nm]:.4g}</td><td>[{cfg['params'][nm]['low']:g}, {cfg['params'][nm]['high']:g}] "
                  f"{cfg['params'][nm]['scale']}</td></tr>" for nm in names)
    env_html = _envelope_section(out_dir / "envelope")
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(cfg['name'])}: tune report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}} td,th{{padding:2px 10px;text-align:right}}
td:first-child,th:first-child{{text-align:left}}</style></head><body>
<h1>{html.escape(cfg['name'])}</h1>
<p>{int(it.max())} iterations of {cfg['optimizer']['pairs']} antithetic pairs x {cfg['optimizer']['perturbations']}
training draws ({cfg['optimizer']['horizon']:g} s); validation: {cfg['validation']['n']} draws, seed
{cfg['validation']['seed']}, every {cfg['validation']['every']} iterations.</p>
<h2>Start vs best (validation draws)</h2>
<table><tr><th></th><th>start (iteration 0)</th><th>best (iteration {best_it})</th></tr>
<tr><td>objective</td><td>{first['val_objective']:.4f}</td><td>{bv['objective']:.4f}</td></tr>
<tr><td>survival</td><td>{first['val_survival']:.1%}</td><td>{bv['survival']:.1%}</td></tr>
<tr><td>time survived / horizon</td><td>{first['val_time_frac']:.3f}</td><td>{bv['time_frac']:.3f}</td></tr></table>
<h2>Parameters</h2>
<table><tr><th>parameter</th><th>start</th><th>best</th><th>bounds</th></tr>{trs}</table>
<p><img src="{curves.name}" width="100%"></p><p><img src="{traj.name}" width="100%"></p>
{env_html}
<h2>Resolved config</h2><pre>{html.escape(yaml.safe_dump(cfg, sort_keys=False))}</pre>
</body></html>
"""
    rep = atomic_write_bytes(out_dir / "report.html", page.encode())
    return {"report": rep, "learning_curves": curves, "params_png": traj}
