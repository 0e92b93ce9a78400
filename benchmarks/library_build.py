"""Wall time of the full gait-library build (issue 4's speed target) and its solver account.

    python -m benchmarks.library_build [--config configs/gait_library.yaml] [--workers N] [--out FILE]
    python -m benchmarks.library_build --summarize-only [--config ...]   # record a finished build

Runs (or resumes) the build of the config, then records from its build directory: the wall
time of the build's completed runs (runs.jsonl; an interrupted run's time is not counted, so
a resumed build reports `resumed: true`), converged count, every gait's attempts, per-gait
iterations / solver seconds / objective distributions, the serial solver time (sum over all
attempts) against the paper's 171 x 263.8 s, and the 30-minute target on this machine.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

PAPER_SERIAL_SECONDS = 171 * 263.8  # paper Sec. III-C: average 263.8 s per gait, 171 gaits
TARGET_WALL_SECONDS = 30 * 60  # issue 4: the full library in <= 30 min on a 2-core machine


def measure(cfg, build_summary: dict | None = None) -> dict:
    from benchmarks._common import environment
    from hzd_jax.gaitbuild.build import read_status, status_path
    from hzd_jax.gaitbuild.config import DEFAULT_SOLVER
    from hzd_jax.gaitlib.summary import distribution, library_file_summary

    bd = cfg.resolved_build_dir
    runs = [json.loads(s) for s in (bd / "runs.jsonl").read_text().splitlines()] if (bd / "runs.jsonl").exists() else []
    gaits, attempt_seconds, attempt_wall = [], [], []
    for vx in cfg.vx_axis:
        for vy in cfg.vy_axis:
            sp = status_path(bd, vx, vy)
            atts = read_status(sp).get("attempts", []) if sp.exists() else []
            for a in atts:
                if a.get("seconds") is not None:
                    attempt_seconds.append(float(a["seconds"]))
                if a.get("wall_seconds") is not None:
                    attempt_wall.append(float(a["wall_seconds"]))
            ok = [a for a in atts if a.get("success")]
            gaits.append({"vx": float(vx), "vy": float(vy), "solved": bool(ok), "attempts": len(atts),
                          "warm_from": ok[0].get("warm_from") if ok else None,
                          "iterations": ok[0].get("iterations") if ok else None,
                          "seconds": ok[0].get("seconds") if ok else None,
                          "objective": ok[0].get("objective") if ok else None,
                          "statuses": [a.get("status") or a.get("error") for a in atts]})
    lib = library_file_summary(cfg.out) if Path(cfg.out).exists() else None
    wall = sum(r["wall_seconds"] for r in runs)
    converged = sum(g["solved"] for g in gaits)
    return {
        "benchmark": "library_build",
        "env": environment(),
        "config": cfg.to_dict(),
        "library": str(cfg.out),
        "model_hash": lib["model_hash"] if lib else None,
        "code_version": lib["code_version"] if lib else None,
        "count": len(gaits),
        "converged": converged,
        "all_converged": converged == len(gaits),
        "wall_seconds": wall,
        "runs": runs,
        "resumed": len(runs) != 1 or bool(runs and runs[0]["solved_before"]),
        "serial_solver_seconds": sum(attempt_seconds),
        "serial_attempt_wall_seconds": sum(attempt_wall),
        "parallel_efficiency": (sum(attempt_wall) / (wall * runs[-1]["workers"])) if runs and wall else None,
        "paper_serial_seconds": PAPER_SERIAL_SECONDS,
        "target_wall_seconds": TARGET_WALL_SECONDS,
        "solver": cfg.solver,
        # only the project's optimizer, all converged, in one uninterrupted run
        "target_met": bool(cfg.solver == DEFAULT_SOLVER and converged == len(gaits) and wall <= TARGET_WALL_SECONDS
                           and len(runs) == 1),
        "per_gait": {
            "iterations": distribution([g["iterations"] for g in gaits if g["solved"]]),
            "seconds": distribution([g["seconds"] for g in gaits if g["solved"]]),
            "objective": distribution([g["objective"] for g in gaits if g["solved"]]),
            "attempts": distribution([g["attempts"] for g in gaits]),
        },
        "failed": [[g["vx"], g["vy"]] for g in gaits if not g["solved"]],
        "gaits": gaits,
        "build_summary": build_summary,
    }


def main() -> None:
    from benchmarks._common import write
    from hzd_jax.gaitbuild.build import build
    from hzd_jax.gaitbuild.config import load_config

    p = argparse.ArgumentParser()
    p.add_argument("--config", default="configs/gait_library.yaml")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--summarize-only", action="store_true", help="do not solve; record the build directory as it is")
    p.add_argument("--out", default=None)
    a = p.parse_args()
    cfg = load_config(a.config)
    s = None
    if not a.summarize_only:
        s = build(cfg, workers=a.workers, progress=lambda m: print(m, flush=True))
    res = measure(cfg, s)
    out = a.out or (f"runs/benchmarks/library_build_{Path(a.config).stem}_cpu{res['env']['cpu_count']}_"
                    f"{res['env']['date'][:10]}.json")
    write(res, out)
    pg = res["per_gait"]
    print(f"{res['converged']}/{res['count']} converged in {res['wall_seconds']:.0f} s wall "
          f"(target {TARGET_WALL_SECONDS} s: {'met' if res['target_met'] else 'NOT met'}); serial solver time "
          f"{res['serial_solver_seconds']:.0f} s (paper {PAPER_SERIAL_SECONDS:.0f} s); per gait: iterations median "
          f"{pg['iterations']['median']}, seconds median {pg['seconds']['median']}, p90 {pg['seconds']['p90']}, "
          f"max {pg['seconds']['max']}")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
