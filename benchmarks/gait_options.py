"""IPOPT settings for the gait NLP, compared interleaved on the same gaits in one process.

    python -m benchmarks.gait_options warm [--structure one two] [--configs default spral ...] [--out FILE]
    python -m benchmarks.gait_options cold [--configs default monotone ...] [--out FILE]

warm: every case is a gait solved from a neighbour 0.1 m/s away (the seeds are the committed
gaits/single/*.npz, so the cases are reproducible); for each case every configuration runs
back to back, so the machine's load hits them alike. cold: (0, 0) from the initial guess.
Each solve records iterations, status, IPOPT wall seconds, the wall time per NLP function
(CasADi's t_wall_*), the max constraint violation, the objective and the 1-min load average.
Solver builds are reported apart: one process builds one solver per (structure, configuration);
configurations of one structure share the derivative functions (optimize._solver).

SPRAL's documentation asks for OMP_CANCELLATION=TRUE and OMP_PROC_BIND=TRUE before the OpenMP
runtime starts (IPOPT 3.14.19 of the casadi wheel ran it without them too, with no warning);
they are set here for every configuration, with OMP_NUM_THREADS=1.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OMP_CANCELLATION", "TRUE")
os.environ.setdefault("OMP_PROC_BIND", "TRUE")

WARM_START = {"ipopt.warm_start_init_point": "yes"}

CONFIGS = {
    "default": {},
    "spral": {"ipopt.linear_solver": "spral"},
    "mumps_metis": {"ipopt.mumps_pivot_order": 5},
    "lbfgs": {"ipopt.hessian_approximation": "limited-memory"},
    "monotone": {"ipopt.mu_strategy": "monotone"},
    # warm starts: the pushes off the bounds and the starting barrier parameter
    "push1e-9": {"ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                 "ipopt.warm_start_slack_bound_push": 1e-9},
    "push1e-3": {"ipopt.warm_start_bound_push": 1e-3, "ipopt.warm_start_mult_bound_push": 1e-3,
                 "ipopt.warm_start_slack_bound_push": 1e-3},
    "mu_init1e-3": {"ipopt.mu_init": 1e-3},
    "mu_init1e-7": {"ipopt.mu_init": 1e-7},
    "no_lam_p": {"calc_lam_p": False},
    "metis_monotone": {"ipopt.mumps_pivot_order": 5, "ipopt.mu_strategy": "monotone"},
    "metis_mu_min1e-9": {"ipopt.mumps_pivot_order": 5, "ipopt.mu_min": 1e-9},
    "metis_lbfgs": {"ipopt.mumps_pivot_order": 5, "ipopt.hessian_approximation": "limited-memory"},
}

# (seed file under gaits/single, target vx, target vy): 0.1 m/s from the seed
WARM_CASES = {
    "one": [("gait_vx+0.00_vy+0.00.npz", 0.1, 0.0), ("gait_vx+0.50_vy+0.00.npz", 0.4, 0.0),
            ("gait_vx+0.50_vy+0.00.npz", 0.6, 0.0), ("gait_vx+1.20_vy+0.00.npz", 1.1, 0.0),
            ("gait_vx-0.60_vy+0.00.npz", -0.5, 0.0)],
    "two": [("gait_vx+0.00_vy+0.40.npz", 0.1, 0.4), ("gait_vx+0.00_vy+0.40.npz", 0.0, 0.3),
            ("gait_vx+1.20_vy+0.40.npz", 1.1, 0.4), ("gait_vx+1.20_vy+0.40.npz", 1.2, 0.3),
            ("gait_vx+0.00_vy+0.10.npz", 0.1, 0.1), ("gait_vx+0.00_vy-0.40.npz", 0.0, -0.3)],
}


def _solve(vx, vy, warm, opts) -> dict:
    from hzd_jax.gait import optimize

    t = time.perf_counter()
    rec = optimize.solve_gait(vx, vy, warm_start=warm, options={"ipopt.max_iter": 1000, **opts})
    wall = time.perf_counter() - t
    s = rec.stats
    return {"vx": vx, "vy": vy, "success": s["success"], "status": s["status"], "iterations": s["iterations"],
            "solve_s": s["seconds"], "solve_cpu_s": s["cpu_seconds"],
            "build_s": s["build_seconds"], "build_cpu_s": s["build_cpu_seconds"], "wall_s": wall, "objective": s["objective"],
            "max_constraint_violation": s["max_constraint_violation"], "timing": s.get("timing"),
            "load_1min": os.getloadavg()[0]}


def _median(xs):
    import numpy as np

    return float(np.median(xs)) if xs else None


def summarize(rows: list[dict], configs: list[str]) -> dict:
    out = {}
    for c in configs:
        r = [x for x in rows if x["config"] == c]
        out[c] = {"n": len(r), "all_success": all(x["success"] for x in r),
                  "median_solve_s": _median([x["solve_s"] for x in r]),
                  "median_solve_cpu_s": _median([x["solve_cpu_s"] for x in r]),
                  "median_iterations": _median([x["iterations"] for x in r]),
                  "median_s_per_iteration": _median([x["solve_s"] / max(x["iterations"], 1) for x in r]),
                  "median_cpu_s_per_iteration": _median([x["solve_cpu_s"] / max(x["iterations"], 1) for x in r]),
                  "max_violation": max((x["max_constraint_violation"] for x in r), default=None),
                  "builds_s": sorted({round(x["build_s"], 2) for x in r if x["build_s"] > 1.0}),
                  "builds_cpu_s": sorted({round(x["build_cpu_s"], 2) for x in r if x["build_s"] > 1.0})}
    return out


def run_warm(structures, configs, repeat=1) -> list[dict]:
    from hzd_jax.gaitlib.record import GaitRecord
    from hzd_jax.model.assets import model_dir

    root = model_dir().parent / "gaits" / "single"
    rows = []
    for st in structures:
        for seed, vx, vy in WARM_CASES[st]:
            warm = GaitRecord.load(root / seed)
            for rep in range(repeat):
                for c in configs:
                    r = {"config": c, "structure": st, "seed": seed, "repeat": rep, **_solve(vx, vy, warm, CONFIGS[c])}
                    rows.append(r)
                    print({k: v for k, v in r.items() if k != "timing"}, flush=True)
    return rows


def run_cold(configs) -> list[dict]:
    rows = []
    for c in configs:
        r = {"config": c, "structure": "one", "seed": None, **_solve(0.0, 0.0, None, CONFIGS[c])}
        rows.append(r)
        print({k: v for k, v in r.items() if k != "timing"}, flush=True)
    return rows


def main() -> None:
    from benchmarks._common import environment, write

    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=("warm", "cold"))
    p.add_argument("--structure", nargs="+", default=["one", "two"], choices=("one", "two"))
    p.add_argument("--configs", nargs="+", default=["default", "spral"])
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    import casadi

    env = environment()
    env.update(casadi=casadi.__version__, load_start=os.getloadavg(),
               omp={k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OMP_CANCELLATION", "OMP_PROC_BIND")})
    t = time.perf_counter()
    rows = run_warm(a.structure, a.configs, a.repeat) if a.mode == "warm" else run_cold(a.configs)
    from hzd_jax.gait import optimize

    res = {"benchmark": f"gait_options_{a.mode}", "env": env, "configs": {c: CONFIGS[c] for c in a.configs},
           "ipopt_defaults": optimize.IPOPT_DEFAULTS, "warm_ipopt": optimize.WARM_IPOPT,
           "wall_s": time.perf_counter() - t, "load_end": os.getloadavg(), "rows": rows}
    if a.mode == "warm":
        res["summary"] = {st: summarize([x for x in rows if x["structure"] == st], a.configs) for st in a.structure}
    else:
        res["summary"] = summarize(rows, a.configs)
    out = a.out or f"runs/benchmarks/gait_options_{a.mode}_cpu_{env['date'][:10]}.json"
    write(res, out)
    print("wrote", out)
    print(res["summary"])


if __name__ == "__main__":
    main()
