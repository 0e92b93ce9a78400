"""The slowest step-to-step mode of each constant-command run in walk_scenarios result files.

    python -m experiments.walk_step_modes RESULTS.json [RESULTS.json ...] [--out FILE] [--json]

For every run whose command is constant (the joystick is skipped) and that walked at least 12 steps,
fits hzd_jax.control.metrics.step_mode to the step-averaged x and y velocities and prints |lambda| and
the period in steps of each axis's dominant root (|lambda| > 1: a growing mode). The velocities are the
ones the walking metric judges (stride-heading frame).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def modes(results: dict, source: str = "") -> list[dict]:
    from hzd_jax.control.metrics import step_mode

    rows = []
    for rid, r in results.items():
        if not isinstance(r, dict) or "step_velocities" not in r:
            continue
        sched = r.get("schedule") or []
        if len(sched) > 1:
            continue
        sv = r["step_velocities"]
        if len(sv) < 12:
            continue
        row = {"source": source, "run": rid, "survived": r.get("survived"), "velocity_error": r.get("velocity_error"),
               "n_steps": len(sv)}
        for i, ax in enumerate("xy"):
            m = step_mode([s["v"][i] for s in sv])
            row[f"{ax}_eig_abs"], row[f"{ax}_period_steps"] = m["eig_abs"], m["period_steps"]
            row[f"{ax}_resid"], row[f"{ax}_amplitude"] = m["resid"], m["amplitude"]
        rows.append(row)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+")
    ap.add_argument("--out")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = []
    for f in a.results:
        p = Path(f)
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise SystemExit(f"{f}: cannot read walk_scenarios results ({e})")
        rows += modes(data, p.name)
    fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
    print(f"{'source':40s} {'run':28s} {'err':>6s} {'|lam_y|':>7s} {'T_y':>5s} {'|lam_x|':>7s} {'T_x':>5s}")
    for r in rows:
        print(f"{r['source'][:40]:40s} {r['run'][:28]:28s} {r['velocity_error']:6.3f} {r['y_eig_abs']:7.3f} "
              f"{fmt(r['y_period_steps']):>5s} {r['x_eig_abs']:7.3f} {fmt(r['x_period_steps']):>5s}")
    if a.out:
        out = Path(a.out)
        tmp = out.with_suffix(out.suffix + ".part")
        tmp.write_text(json.dumps({"_note": "experiments.walk_step_modes " + " ".join(a.results), "rows": rows}, indent=1))
        tmp.replace(out)
    if a.json:
        print(json.dumps({"rows": rows}))
    return rows


if __name__ == "__main__":
    main()
