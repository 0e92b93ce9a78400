"""The lab's walking sweeps on a GPU: smoke_walk with fp32 matmuls at JAX's default precision (TF32 on
H100/H200) and at 'highest', per-robot results to compare with a CPU run; and one chunk of
walk_robustness (1120 robots, the heightfield scene) for throughput and device memory.

    python3 -m experiments.gpu_walk_check OUT_DIR [--library PATH] [--robust-seconds 1.0]

Writes OUT_DIR/gpu_walk_check.json after each sweep (so a cut-off run keeps what it finished).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
# set, so that hzd_jax.lab.sweep.setup_jax leaves the precision to this program (it sets 'highest' otherwise)
os.environ.setdefault("JAX_DEFAULT_MATMUL_PRECISION", "default")


def main(argv=None):
    a = argparse.ArgumentParser()
    a.add_argument("out")
    a.add_argument("--library", default="gaits/single/gait_vx+0.50_vy+0.00.npz")
    a.add_argument("--robust-seconds", type=float, default=1.0)
    a.add_argument("--runs-dir", default="/tmp/gpu_walk_runs")
    args = a.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from hzd_jax.lab import config, sweep

    sweep.setup_jax()
    import jax
    import mujoco

    res = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "devices": [str(d) for d in jax.devices()],
           "jax": jax.__version__, "mujoco": mujoco.__version__, "python": platform.python_version(),
           "library": args.library, "code_version": sweep.code_version()}
    try:
        import subprocess

        res["gpu"] = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total", "--format=csv,noheader"],
                                    capture_output=True, text=True, timeout=30).stdout.strip()
    except Exception as e:  # noqa: BLE001
        res["gpu"] = f"unknown ({e})"

    def run(name, cfg, precision):
        jax.config.update("jax_default_matmul_precision", precision)
        d = Path(args.runs_dir) / name
        t0 = time.perf_counter()
        s = sweep.run_sweep(cfg, d, progress=False)
        wall = time.perf_counter() - t0
        t = sweep.read_table(sweep.table_path(d / "results"))
        st = jax.devices()[0].memory_stats() or {}
        r = {k: s[k] for k in ("rollouts", "compile_seconds", "run_seconds", "rollouts_per_s", "physics_steps_per_s",
                               "causes", "nan_rollouts", "survival_rate")}
        r.update(precision=precision or "default", wall_s=wall, duration=cfg.duration, chunk_size=cfg.chunk_size,
                 peak_device_mb_so_far=st.get("peak_bytes_in_use", 0) / 2**20)
        if len(t["rollout"]) <= 64:
            for k in ("fail_time", "distance", "steps", "vel_rmse", "out_rmse", "height_min"):
                r[k] = [None if v != v else float(v) for v in t[k]]
            r["cause"] = [str(c) for c in t["cause"]]
        res[name] = r
        (out / "gpu_walk_check.json").write_text(json.dumps(res, indent=1) + "\n")
        print(name, json.dumps({k: v for k, v in r.items() if not isinstance(v, list)}), flush=True)

    smoke = config.with_library(config.load_config("configs/smoke_walk.yaml"), args.library)
    run("smoke_default", smoke, None)
    run("smoke_highest", smoke, "highest")
    big = config.with_library(config.load_config("configs/walk_robustness.yaml"), args.library)
    data = config.resolved(big)
    data["grid"]["push.force"] = [75]  # 7 x 5 x 1 x 32 = 1120 rollouts = one chunk
    data["duration"] = args.robust_seconds
    run("robust_chunk_highest", config.from_dict(data, "walk_robustness (one chunk)"), "highest")


if __name__ == "__main__":
    main()
