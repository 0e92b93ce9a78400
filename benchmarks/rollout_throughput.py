"""Closed-loop rollout throughput against batch size: controller + physics + metrics vs physics alone.

    python3 -m benchmarks.rollout_throughput [--batches 1 16 64] [--seconds 0.5] [--out FILE]

Robot-steps per second count physics steps (2 kHz; the controller runs every 2nd step). Both
variants run on the same batch of randomized robots (mass U(0.9, 1.1) x nominal, friction
U(0.5, 1.2), one 60 N push at 0.2 s) in the same process: closed loop = the sweep's compiled
rollout (standing PD hold, sensing, pushes, running metrics, no trajectory recording);
physics alone = lax.scan of mjx.step with the keyframe's constant motor torques on the same
batched model. Compile time is measured apart from run time (lower().compile(), then
block_until_ready); memory is the process's peak RSS on CPU and the device's peak bytes in use on
GPU (XLA_PYTHON_CLIENT_PREALLOCATE=false). Defaults: batches 1 16 64 on CPU, 1024 4096 16384 on GPU.
Runs from the repository root without casadi.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()


def _memory() -> dict:
    import jax

    out = {"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    try:
        st = jax.devices()[0].memory_stats() or {}
        if "peak_bytes_in_use" in st:
            out["device_peak_mb"] = st["peak_bytes_in_use"] / 2**20
    except Exception:  # CPU devices have no memory stats
        pass
    return out


def measure(batch: int, seconds: float, seed: int = 0) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from mujoco import mjx

    from hzd_jax.lab import config, sweep

    cfg = config.from_dict({"name": "throughput", "duration": seconds, "chunk_size": batch, "record_hz": 50,
                            "fixed": {"push.force": 60.0, "push.time": 0.2, "push.direction": 90.0},
                            "random": {"n": batch, "axes": {
                                "plant.mass_scale": {"dist": "uniform", "low": 0.9, "high": 1.1},
                                "plant.friction": {"dist": "uniform", "low": 0.5, "high": 1.2}}}},
                           "benchmark")
    g = sweep._Group(cfg, "plane", record=False)
    samples = sweep.samples(cfg)
    t0 = time.perf_counter()
    mx, in_axes, dxb, robot, _ = g.inputs(list(range(batch)), samples, sweep.seeds(cfg)["noise"])
    prep = time.perf_counter() - t0
    n_phys = round(seconds * 1000) * 2
    out = {"batch": batch, "seconds_simulated": seconds, "physics_steps": n_phys, "prepare_s": prep,
           "load_average_before": os.getloadavg()}
    # closed loop (compiled inside the group on first call)
    met, _ = g(mx, in_axes, dxb, robot)
    t1 = time.perf_counter()
    met, _ = g(mx, in_axes, dxb, robot)
    run = time.perf_counter() - t1
    alive = np.asarray(met.alive)
    out["closed_loop"] = {"compile_s": g.compile_seconds, "run_s": run, "robot_steps_per_s": batch * n_phys / run,
                          "survived": int(alive.sum()), "nan": int((np.asarray(met.cause) == 2).sum()), **_memory()}
    # physics alone on the same robots
    ctrl = jnp.asarray(g.m.key("stand").ctrl, dxb.ctrl.dtype)

    def physics(mx, dx):
        dx = dx.replace(ctrl=ctrl)
        return jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), dx, None, length=n_phys)[0]

    t0 = time.perf_counter()
    fn = jax.jit(jax.vmap(physics, in_axes=(in_axes, 0))).lower(mx, dxb).compile()
    comp = time.perf_counter() - t0
    jax.block_until_ready(fn(mx, dxb))
    t1 = time.perf_counter()
    d = jax.block_until_ready(fn(mx, dxb))
    run_p = time.perf_counter() - t1
    out["physics_only"] = {"compile_s": comp, "run_s": run_p, "robot_steps_per_s": batch * n_phys / run_p,
                           "nan": int((~np.isfinite(np.asarray(d.qpos)).all(axis=1)).sum()), **_memory()}
    out["controller_overhead"] = run / run_p - 1.0
    out["load_average_after"] = os.getloadavg()  # other processes on the machine skew CPU timings
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--batches", type=int, nargs="+", default=None)
    p.add_argument("--seconds", type=float, default=None, help="simulated seconds per rollout (default 0.5 CPU, 2 GPU)")
    p.add_argument("--out", default=None)
    a = p.parse_args()
    from hzd_jax.lab import sweep

    sweep.setup_jax()
    import jax

    from benchmarks._common import environment, write
    from hzd_jax.model import assets

    gpu = jax.default_backend() != "cpu"
    batches = a.batches or ([1024, 4096, 16384] if gpu else [1, 16, 64])
    seconds = a.seconds or (2.0 if gpu else 0.5)
    res = {"benchmark": "rollout_throughput", "model_hash": assets.file_hash(), "env": environment(),
           "controller": "stand (joint PD hold)", "counting": "physics steps (2 kHz) x robots per wall second",
           "runs": []}
    out = a.out or f"runs/benchmarks/rollout_throughput_{jax.default_backend()}_{res['env']['date'][:10]}.json"
    for b in batches:
        r = measure(b, seconds)
        res["runs"].append(r)
        write(res, out)  # after every batch size: a partial result survives an interruption
        c, f = r["closed_loop"], r["physics_only"]
        print(f"batch {b}: closed loop {c['robot_steps_per_s']:.0f} robot-steps/s (compile {c['compile_s']:.1f} s), "
              f"physics alone {f['robot_steps_per_s']:.0f} (compile {f['compile_s']:.1f} s), "
              f"controller overhead {100 * r['controller_overhead']:.0f} %, peak RSS {c['peak_rss_mb']:.0f} MB"
              + (f", device peak {c.get('device_peak_mb', 0):.0f} MB" if gpu else ""), flush=True)
    res["casadi_imported"] = "casadi" in sys.modules
    write(res, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
