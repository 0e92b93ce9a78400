"""Robustness envelopes of several one-factor-at-a-time sweeps (e.g. one config with different gains) in one
figure: survival against each factor, one line per run, and a table of the tolerated ranges.

    python -m experiments.envelope_compare RUN_DIR [RUN_DIR ...] [--names A,B,...] --out FILE.png [--json FILE]

Each RUN_DIR is an `hzd sweep` run of a config with `factors` (lab.report.envelope: tolerated = the widest
run of values around base with survival >= 90 %). The factors shown are those of the first run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from experiments.sweep_ab import load
from hzd_jax.lab.report import (ENVELOPE_SURVIVAL, envelope, envelope_x, factors_of, panel_grid, save_panels,
                                 survival_panel, tolerated_text)


def envelopes(tables: list[dict]) -> list[list[dict]]:
    """lab.report.envelope of each table, over the first table's factors (in their order)."""
    if any("factor" not in t for t in tables):
        raise ValueError("every run must come from a config with `factors` (its table has no 'factor' column)")
    factors = factors_of(tables[0])
    return [envelope(t, factors) for t in tables]


def figure(envs: list[list[dict]], names: list[str], path: Path) -> Path:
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


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--names", help="labels of the runs, comma-separated (default: the directory names)")
    ap.add_argument("--out", required=True, help="figure (.png)")
    ap.add_argument("--json", help="the envelopes as JSON")
    a = ap.parse_args(argv)
    names = a.names.split(",") if a.names else [Path(r).name for r in a.runs]
    if len(names) != len(a.runs):
        raise SystemExit(f"--names: {len(a.runs)} labels expected, got {len(names)}")
    try:
        envs = envelopes([load(r) for r in a.runs])
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(f"envelope_compare: {e}") from None
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure(envs, names, out)
    res = {"runs": dict(zip(names, a.runs)), "figure": str(out),
           "tolerated": {e["factor"]: {name: env[i]["tolerated"] for name, env in zip(names, envs)}
                         for i, e in enumerate(envs[0])}}
    for k, v in res["tolerated"].items():
        print(f"{k}: " + ", ".join(f"{n} {t}" for n, t in v.items()))
    if a.json:
        tmp = Path(a.json).with_suffix(".json.part")
        tmp.write_text(json.dumps({**res, "envelopes": dict(zip(names, envs))}, indent=1))
        tmp.replace(a.json)
    return res


if __name__ == "__main__":
    main()
