"""Paired comparison of two lab sweeps that drew the same samples (same config but the controller, same
seed): overall survival, discordant pairs, and survival along every swept axis for both.

    python -m experiments.sweep_ab RUN_A RUN_B [--names A,B] [--bins 4] [--common] [--out FILE.json]

RUN_A / RUN_B are `hzd sweep` run directories (their results.parquet, or the finished chunks of an
interrupted sweep; --common then compares the rollouts both have). Rows are matched by `rollout`;
every sample column (command.*, push.*, plant.*, gains.*, terrain.*, sensing.*) must agree, otherwise the
two sweeps did not draw the same perturbations and the comparison would be unpaired (an error says which
column differs). Axes with more than 8 distinct values are cut into --bins quantile bins. For
one-factor-at-a-time sweeps (a `factors` config) a factor's axis counts only the rollouts that vary it
and the nominal ones, and the summary adds both runs' envelopes (lab.report.envelope).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hzd_jax.lab.report import axis_groups, envelope, factor_rows, factors_of

SAMPLE_PREFIXES = ("command.", "push.", "plant.", "gains.", "terrain.", "sensing.")


def load(run_dir) -> dict[str, np.ndarray]:
    """A sweep's result table (lab.sweep's format), rows sorted by rollout."""
    from hzd_jax.lab.sweep import read_table, table_path

    run_dir = Path(run_dir)
    path = table_path(run_dir / "results")
    chunks = sorted((run_dir / "chunks").glob("chunk_*.*"))
    if path.exists():
        t = read_table(path)
    elif chunks:  # an interrupted sweep: the chunks it finished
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


def compare(a: dict, b: dict, bins: int = 4) -> dict:
    """Paired summary of two result tables (dicts of equal-length arrays)."""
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_a")
    ap.add_argument("run_b")
    ap.add_argument("--names", default="A,B", help="labels of the two runs, comma-separated")
    ap.add_argument("--bins", type=int, default=4)
    ap.add_argument("--common", action="store_true",
                    help="compare the rollouts both runs have (an interrupted sweep: its finished chunks)")
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    names = args.names.split(",")
    if len(names) != 2:
        raise SystemExit(f"--names: two labels separated by ',', got {args.names!r}")
    try:
        ta, tb = load(args.run_a), load(args.run_b)
        if args.common:
            ta, tb = common(ta, tb)
        res = {"runs": {names[0]: str(args.run_a), names[1]: str(args.run_b)}, **compare(ta, tb, args.bins)}
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(f"sweep_ab: {e}") from None
    a, b = names
    print(f"{res['rollouts']} paired rollouts: survival {a} {res['survival'][0]:.3f}, {b} {res['survival'][1]:.3f}; "
          f"only {a} {res['only_a']}, only {b} {res['only_b']}, both {res['both_survive']}, neither {res['neither']}")
    for k, e in res.get("envelope", {}).items():
        print(f"  envelope {k} (base {e['base']}): tolerated {a} {e['tolerated'][0]}, {b} {e['tolerated'][1]}")
    for k, rows in res["axes"].items():
        cells = ", ".join(f"{r['value']}: {r['survival'][0]:.2f}/{r['survival'][1]:.2f}" for r in rows)
        print(f"  {k} ({a}/{b}): {cells}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(args.out).with_suffix(".json.part")
        tmp.write_text(json.dumps(res, indent=1))
        tmp.replace(args.out)
    return res


if __name__ == "__main__":
    main()
