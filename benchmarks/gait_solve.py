"""Gait solve times: cold start vs warm start from a 0.1 m/s neighbour, and the solver choices
(exact Hessian vs L-BFGS, MUMPS vs SPRAL, MX graph vs expanded SX), all in one run.

    python -m benchmarks.gait_solve [--configs default lbfgs spral mx] [--out FILE]

Each configuration builds its solver once (build time reported apart), solves (0, 0) cold,
then (0.1, 0) and (0.2, 0) warm-started from the previous gait. Run one benchmark at a
time: IPOPT/MUMPS is single-threaded (OMP_NUM_THREADS=1), the numbers are wall times (and
`solve_cpu_s`, the process's CPU time, which a shared machine disturbs less).
For the settings compared case by case (linear solver, ordering, mu strategy, warm-start pushes)
see benchmarks/gait_options.py.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
# SPRAL's documentation asks for these before the OpenMP runtime starts (IPOPT 3.14.19 in the
# casadi 3.7 wheel ran SPRAL without them too, with no warning: checked on a small NLP)
os.environ.setdefault("OMP_CANCELLATION", "TRUE")
os.environ.setdefault("OMP_PROC_BIND", "TRUE")

CONFIGS = {
    "default": {},
    "lbfgs": {"ipopt.hessian_approximation": "limited-memory"},
    "spral": {"ipopt.linear_solver": "spral"},
    "mx": {"expand": False},
}


def run(name: str, opts: dict) -> dict:
    from hzd_jax.gait import optimize

    opts = {"ipopt.max_iter": 1000, **opts}
    rows = []
    prev = None
    for vx in (0.0, 0.1, 0.2):
        t = time.perf_counter()
        rec = optimize.solve_gait(vx, 0.0, warm_start=prev, options=opts)
        wall = time.perf_counter() - t
        s = rec.stats
        rows.append({"vx": vx, "start": "cold" if prev is None else "warm", "success": s["success"],
                     "status": s["status"], "iterations": s["iterations"], "solve_s": s["seconds"],
                     "solve_cpu_s": s.get("cpu_seconds"), "build_cpu_s": s.get("build_cpu_seconds"),
                     "build_s": s["build_seconds"], "wall_s": wall, "objective": s["objective"],
                     "max_constraint_violation": s["max_constraint_violation"]})
        print(name, rows[-1], flush=True)
        prev = rec if s["success"] else None
    return {"config": name, "options": opts, "solves": rows}


def main() -> None:
    from benchmarks._common import environment, write

    p = argparse.ArgumentParser()
    p.add_argument("--configs", nargs="+", default=list(CONFIGS))
    p.add_argument("--out", default=None)
    a = p.parse_args()
    res = {"benchmark": "gait_solve", "env": environment(), "results": [run(c, CONFIGS[c]) for c in a.configs]}
    out = a.out or f"runs/benchmarks/gait_solve_{res['env']['date'][:10]}.json"
    write(res, out)
    print("wrote", out)


if __name__ == "__main__":
    main()
