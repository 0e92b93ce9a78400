"""End-to-end sweep throughput against the closed-loop benchmark on the same scene and batch.

    python3 -m benchmarks.sweep_e2e [--config configs/bench_e2e.yaml] [--robots N] [--seconds S]
        [--closed-loop-seconds S] [--out FILE]

Runs `hzd_jax.lab.sweep.run_sweep` on the config (4096 walking rollouts x 10 s on the heightfield
scene, every random axis, recording on; --robots / --seconds override random.n and duration, e.g.
32 x 0.5 s on a CPU) into a fresh run directory, then, in the same process, the closed-loop
benchmark (benchmarks.walking_throughput.measure) with the config's gait library on the rough scene
at the sweep's batch width. Reports the sweep's wall time (everything: sampling, compile, host work,
device, files, gather), its compile time, physics steps/s end to end (robots x duration x 2 kHz /
wall; and over the run time without compile), and their ratios to the closed loop. JSON to
runs/benchmarks/. Run twice for the time from the persistent compilation cache.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def main() -> None:
    import jax

    from benchmarks._common import environment, write
    from benchmarks.walking_throughput import measure
    from hzd_jax.interface import CONTROL_DT
    from hzd_jax.lab import config, sweep

    p = argparse.ArgumentParser()
    p.add_argument("--config", default="configs/bench_e2e.yaml")
    p.add_argument("--robots", type=int, default=None, help="random.n (default: the config's)")
    p.add_argument("--seconds", type=float, default=None, help="duration [s] (default: the config's)")
    p.add_argument("--closed-loop-seconds", type=float, default=1.0,
                   help="simulated time of the closed-loop measurement [s] (at most the sweep's duration)")
    p.add_argument("--out", default=None)
    a = p.parse_args()
    data = config.resolved(config.load_config(a.config))
    if a.robots:
        data["random"]["n"] = a.robots
    if a.seconds:
        data["duration"] = a.seconds
    cfg = config.from_dict(data)
    n_sub = 2  # physics steps per control step (CONTROL_DT / timestep)
    steps = cfg.n_rollouts() * round(cfg.duration / CONTROL_DT) * n_sub
    env = environment()
    res = {"benchmark": "sweep_e2e", "config": a.config, "robots": cfg.n_rollouts(), "seconds": cfg.duration,
           "env": env}
    out = a.out or f"runs/benchmarks/sweep_e2e_{jax.default_backend()}_{env['date'][:10]}.json"
    with tempfile.TemporaryDirectory(prefix="sweep_e2e_") as d:
        t0 = time.perf_counter()
        s = sweep.run_sweep(cfg, os.path.join(d, "run"), progress=False, config_path=a.config)
        wall = time.perf_counter() - t0
    compile_s = sum(s["compile_seconds"].values())
    (batch,) = [b["batch"] for b in s["batch"].values()]
    res["sweep"] = {"wall_s": wall, "compile_s": compile_s, "run_s": s["run_seconds"], "chunks": s["chunks"],
                    "batch": s["batch"], "survival_rate": s["survival_rate"],
                    "steps_per_s_end_to_end": steps / wall, "steps_per_s_without_compile": steps / (wall - compile_s)}
    print(res["sweep"], flush=True)
    write(res, out)
    cl = measure(str(sweep.library_of(cfg)[0]), batch, min(a.closed_loop_seconds, cfg.duration), "rough",
                 physics_alone=False)
    res["closed_loop"] = cl
    r = cl["closed_loop_steps_per_s"]
    res["ratio_end_to_end"] = res["sweep"]["steps_per_s_end_to_end"] / r
    res["ratio_without_compile"] = res["sweep"]["steps_per_s_without_compile"] / r
    print(cl, "\nratio end to end", res["ratio_end_to_end"], "without compile", res["ratio_without_compile"])
    write(res, out)
    print("wrote", out)


if __name__ == "__main__":
    main()
