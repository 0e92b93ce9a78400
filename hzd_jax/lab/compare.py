"""Comparison of lab sweeps run on the same samples (`hzd compare RUN_DIR...`).

Every run is compared with the first one (the baseline), paired by rollout: overall survival, discordant
pairs and survival along every swept axis. Runs must have drawn the same perturbations (same config but the
controller, same seed): every sample column (command.*, push.*, plant.*, gains.*, terrain.*, sensing.*) must
agree, otherwise the comparison would be unpaired and is refused with the column's name. Axes with more than
8 distinct values are cut into `bins` quantile bins. For one-factor-at-a-time sweeps (a config with
`factors`) a factor's axis counts only the rollouts that vary it and the nominal ones, and the summary adds
every run's robustness envelope (lab.report.envelope) and one figure with all of them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .report import (ENVELOPE_SURVIVAL, axis_groups, envelope, envelope_x, factor_rows, factors_of, panel_grid,
                     save_panels, survival_panel, tolerated_text)
from .sweep import read_table, table_path

SAMPLE_PREFIXES = ("command.", "push.", "plant.", "gains.", "terrain.", "sensing.")


def load(run_dir) -> dict[str, np.ndarray]:
    """A sweep's result table (lab.sweep's format), rows sorted by rollout; an interrupted sweep's finished
    chunks when it has no final table."""
    run_dir = Path(run_dir)
    path = table_path(run_dir / "results")
    chunks = sorted((run_dir / "chunks").glob("chunk_*.*"))
    if path.exists():
        t = read_table(path)
    elif chunks:
        parts = [read_table(c) for c in chunks]
        t = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    else:
        raise FileNotFoundError(f"{path}: no results (run `hzd sweep` into {run_dir} first)")
    order = np.argsort(np.asarray(t["rollout"]))
    return {k: np.asarray(v)[order] for k, v in t.items()}


def common(a: dict, b: dict) -> tuple[dict, dict]:
    """The rows of both tables whose rollout index is in both (e.g. one sweep was interrupted)."""
    keep = np.intersect1d(a["rollout"], b["rollout"])
    pick = lambda t: {k: v[np.isin(t["rollout"], keep)] for k, v in t.items()}  # noqa: E731 (rows are sorted)
    return pick(a), pick(b)


def paired(a: dict, b: dict, bins: int = 4) -> dict:
    """Paired summary of two result tables (dicts of equal-length arrays, same rollouts and samples)."""
    if not np.array_equal(a["rollout"], b["rollout"]):
        raise ValueError(f"the sweeps have different rollouts ({len(a['rollout'])} and {len(b['rollout'])}); "
                         "--common compares the rollouts both have")
    axes = [k for k in a if k.startswith(SAMPLE_PREFIXES)]
    for k in axes:
        va, vb = a[k], b.get(k)
        same = vb is not None and (np.array_equal(va, vb) if va.dtype.kind in "OUSb" else np.allclose(va, vb, equal_nan=True))
        if not same:
            raise ValueError(f"column {k!r} differs between the sweeps: the samples are not paired")
    sa, sb = a["survived"].astype(bool), b["survived"].astype(bool)
    out = {"rollouts": int(len(sa)),
           "survival": [float(sa.mean()), float(sb.mean())],
           "mean_t_survived": [float(np.mean(a["t_survived"])), float(np.mean(b["t_survived"]))],
           "both_survive": int((sa & sb).sum()), "only_a": int((sa & ~sb).sum()), "only_b": int((~sa & sb).sum()),
           "neither": int((~sa & ~sb).sum()), "axes": {}}
    if "factor" in a and not np.array_equal(a["factor"], b.get("factor")):
        raise ValueError("column 'factor' differs between the sweeps: the samples are not paired")
    for k in axes:
        if a[k].dtype.kind not in "OUS" and len(np.unique(a[k])) <= 1:
            continue  # a fixed number: nothing to compare along
        rows = factor_rows(a, k)
        ra, rb = sa[rows], sb[rows]
        groups = axis_groups(a[k][rows], max_levels=8, n_bins=bins)
        out["axes"][k] = [{"value": _label(v, last=i == len(groups) - 1), "n": int(s.sum()),
                           "survival": [float(ra[s].mean()), float(rb[s].mean())]} for i, (v, s) in enumerate(groups)]
    if "factor" in a:
        factors = factors_of(a)
        ea, eb = envelope(a, factors), envelope(b, factors)
        out["envelope"] = {x["factor"]: {"base": x["base"], "tolerated": [x["tolerated"], y["tolerated"]]}
                           for x, y in zip(ea, eb)}
    return out


def _label(value, last: bool):
    """A group's value for the JSON: the level, or its quantile bin as text ([lo, hi), the last one closed)."""
    if isinstance(value, tuple):
        return f"[{value[0]:.4g}, {value[1]:.4g}{']' if last else ')'}"
    return value if isinstance(value, str) else float(value)


def envelopes(tables: list[dict]) -> list[list[dict]]:
    """lab.report.envelope of each table, over the first table's factors (in their order)."""
    if any("factor" not in t for t in tables):
        raise ValueError("every run must come from a config with `factors` (its table has no 'factor' column)")
    factors = factors_of(tables[0])
    return [envelope(t, factors) for t in tables]


def fig_envelopes(envs: list[list[dict]], names: list[str], path: Path) -> Path:
    """Survival against each factor, one line per run, the tolerated range in the legend."""
    fig, axes = panel_grid(len(envs[0]))
    for j, ax in enumerate(axes):
        e0 = envs[0][j]
        for env, name in zip(envs, names):
            e = env[j]
            ax.plot(envelope_x(e)[1], [r["survival"] for r in e["values"]], "o-", ms=4, label=f"{name} ({tolerated_text(e)})")
        if isinstance(e0["base"], str):
            ax.set_xticks(np.arange(len(e0["values"])), [r["value"] for r in e0["values"]], fontsize=8)
        else:
            ax.axvline(e0["base"], color="k", lw=0.8, ls=":")
        ax.axhline(ENVELOPE_SURVIVAL, color="gray", lw=0.8, ls="--")
        survival_panel(ax, f"{e0['factor']} [{e0['unit']}]")
        ax.legend(fontsize=6, loc="lower left", title="run (tolerated)", title_fontsize=6)
    return save_panels(fig, f"robustness envelopes, one factor at a time (dotted: nominal; dashed: {ENVELOPE_SURVIVAL:.0%})", path)


def compare_runs(run_dirs: list, names: list[str] | None = None, out: str | Path | None = None,
                 bins: int = 4, common_rollouts: bool = False) -> dict:
    """Every run against the first: `paired` summaries, and with `factors` every run's envelope. With `out`,
    writes OUT/compare.json (atomically) and, for one-factor-at-a-time sweeps, OUT/envelopes.png."""
    if len(run_dirs) < 2:
        raise ValueError(f"hzd compare needs at least two run directories, got {len(run_dirs)}")
    names = list(names) if names else [Path(r).name for r in run_dirs]
    if len(names) != len(run_dirs) or len(set(names)) != len(names):
        raise ValueError(f"--names: {len(run_dirs)} distinct labels expected, got {names}")
    tables = [load(r) for r in run_dirs]
    res: dict = {"runs": dict(zip(names, map(str, run_dirs))), "baseline": names[0], "paired": {}}
    for name, t in zip(names[1:], tables[1:]):
        a, b = common(tables[0], t) if common_rollouts else (tables[0], t)
        res["paired"][name] = paired(a, b, bins)
    if all("factor" in t for t in tables):
        envs = envelopes(tables)
        res["tolerated"] = {e["factor"]: {n: env[i]["tolerated"] for n, env in zip(names, envs)}
                            for i, e in enumerate(envs[0])}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if "tolerated" in res:
            res["figure"] = str(fig_envelopes(envs, names, out / "envelopes.png"))
        res["json"] = str(out / "compare.json")
        tmp = out / ".compare.json.part"
        tmp.write_text(json.dumps({**res, **({"envelopes": dict(zip(names, envs))} if "tolerated" in res else {})},
                                  indent=1))
        tmp.replace(out / "compare.json")
    return res


def summary_text(res: dict) -> str:
    """The human-readable lines of `hzd compare`."""
    a = res["baseline"]
    lines = []
    for b, r in res["paired"].items():
        lines.append(f"{a} vs {b}, {r['rollouts']} paired rollouts: survival {r['survival'][0]:.3f} / {r['survival'][1]:.3f}; "
                     f"only {a} {r['only_a']}, only {b} {r['only_b']}, both {r['both_survive']}, neither {r['neither']}")
        for k, rows in r["axes"].items():
            cells = ", ".join(f"{x['value']}: {x['survival'][0]:.2f}/{x['survival'][1]:.2f}" for x in rows)
            lines.append(f"  {k} ({a}/{b}): {cells}")
    for k, v in res.get("tolerated", {}).items():
        lines.append(f"envelope {k}: " + ", ".join(f"{n} {t}" for n, t in v.items()))
    if "json" in res:
        lines.append(f"wrote {res['json']}" + (f" and {res['figure']}" if "figure" in res else ""))
    return "\n".join(lines)
