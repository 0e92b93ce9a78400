"""Machine and version facts recorded with every benchmark result."""

from __future__ import annotations

import datetime
import json
import os
import platform
from pathlib import Path


def environment() -> dict:
    import jax
    import mujoco
    import numpy

    try:
        import subprocess

        gpu = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=20).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        gpu = None
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.uname().processor,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jax_backend": jax.default_backend(),
        "jax_devices": [str(d) for d in jax.devices()],
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
        "gpu": gpu,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def write(result: dict, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".part")
    tmp.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    tmp.replace(out)
    return out


def time_jit(fn, args, reps: int, blocks: int = 1) -> dict:
    """Compile time of jax.jit(fn) at args (lower().compile()) and the run time per call [us]:
    the best over `blocks` blocks of `reps` calls (blocks > 1 on shared machines)."""
    import time

    import jax

    t0 = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    t1 = time.perf_counter()
    jax.block_until_ready(c(*args))
    best = float("inf")
    for _ in range(blocks):
        t2 = time.perf_counter()
        for _ in range(reps):
            r = c(*args)
        jax.block_until_ready(r)
        best = min(best, (time.perf_counter() - t2) / reps)
    return {"compile_s": t1 - t0, "run_us": best * 1e6}
