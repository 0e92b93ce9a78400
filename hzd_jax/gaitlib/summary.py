"""Summary of a library file: grid, converged count, failed gaits, and the distribution of the
solver's per-gait iterations, seconds and objective (the `hzd gaits info` and build summary).
No JAX: reads the file with NumPy only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .record import load_library_arrays


def distribution(values) -> dict:
    """{n, min, median, mean, p90, max} of the finite values (None entries when there are none)."""
    v = np.asarray([x for x in np.ravel(values) if x is not None], float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "min": None, "median": None, "mean": None, "p90": None, "max": None}
    return {"n": int(v.size), "min": float(v.min()), "median": float(np.median(v)), "mean": float(v.mean()),
            "p90": float(np.percentile(v, 90)), "max": float(v.max())}


def library_file_summary(path: str | Path, model_hash: str | None = None) -> dict:
    """Summary dict of a library file (keys: library, vx, vy, count, solved, failed, iterations,
    seconds, objective, max_constraint_violation, attempts, model_hash, code_version, cost_weights,
    built_by (command, wall time of the run that wrote it and of all the build's runs), ...)."""
    arrays, meta = load_library_arrays(path, model_hash)
    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    solved = np.asarray(arrays["solved"], bool)
    failed = [[float(vx[i]), float(vy[j])] for i, j in zip(*np.nonzero(~solved))]
    s = {"library": str(path), "vx": vx.tolist(), "vy": vy.tolist(), "count": int(solved.size),
         "solved": int(solved.sum()), "failed": failed, "format_version": meta.get("format_version"),
         "degree": meta.get("degree"), "step_time": meta.get("step_time"), "model_hash": meta.get("model_hash"),
         "code_version": meta.get("code_version"), "cost_weights": meta.get("cost_weights"),
         "solver": meta.get("solver")}
    for k in ("iterations", "seconds", "objective", "max_constraint_violation"):
        a = arrays.get(f"stat_{k}")
        s[k] = distribution(a[solved]) if a is not None else distribution([])
    gaits = (meta.get("build") or {}).get("gaits") or []
    s["attempts"] = distribution([len(g.get("attempts", [])) for g in gaits])
    s["retried"] = [[g["vx"], g["vy"]] for g in gaits if len(g.get("attempts", [])) > 1]
    b = meta.get("build") or {}
    run = b.get("run") or {}
    s["built_by"] = {"command": run.get("command"), "wall_seconds": run.get("wall_seconds"),
                     "wall_seconds_all_runs": b.get("wall_seconds_all_runs"), "runs": b.get("runs"),
                     "date": b.get("date")}
    return s


def format_summary(s: dict) -> str:
    """The summary table printed by `hzd gaits build` and `hzd gaits info`."""
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    vx, vy = s["vx"], s["vy"]
    lines = [f"gait library {s['library']}",
             f"  grid: vx {vx[0]:+.2f}..{vx[-1]:+.2f} ({len(vx)}) x vy {vy[0]:+.2f}..{vy[-1]:+.2f} ({len(vy)})",
             f"  converged: {s['solved']}/{s['count']}" + (f"; failed: {s['failed']}" if s["failed"] else ""),
             f"  {'':<26}{'min':>11}{'median':>11}{'mean':>11}{'p90':>11}{'max':>11}"]
    for k, fmt in (("iterations", ".0f"), ("seconds", ".2f"), ("objective", ".4g"),
                   ("max_constraint_violation", ".2e"), ("attempts", ".0f")):
        d = s.get(k) or {}
        lines.append(f"  {k:<26}" + "".join(f"{f(d.get(q), fmt):>11}" for q in ("min", "median", "mean", "p90", "max")))
    bb, cv = s.get("built_by") or {}, s.get("code_version") or {}
    if bb.get("command") or bb.get("wall_seconds") is not None:
        lines.append(f"  built by: {bb.get('command') or '-'} ({f(bb.get('wall_seconds'), '.0f')} s; "
                     f"{f(bb.get('wall_seconds_all_runs'), '.0f')} s over {bb.get('runs')} run(s)), code "
                     f"{cv.get('git_describe') or cv.get('package')}")
    if s.get("wall_seconds") is not None:
        lines.append(f"  wall time this run: {s['wall_seconds']:.1f} s with {s.get('workers')} worker(s) "
                     f"({s.get('executor')}); solved this run {s.get('solved_this_run')}, "
                     f"before {s.get('solved_before')}, attempts {s.get('attempts_this_run')}")
    return "\n".join(lines)
