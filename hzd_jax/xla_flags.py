"""XLA CPU settings for every entry point that runs JAX on a CPU (no jax import here: set them first).

docs/pitfalls.md: batched MJX on a 2-core CPU stalled (all XLA threads idle, the main thread waiting) with
XLA's defaults; these settings cleared it. They also fix the float32 rounding that `hzd walk`, the lab
and the tests share: a walking run near its stability margin reads differently under XLA's defaults
(hzd_jax/control/README.md, "Float32 and XLA CPU flags"). They do not affect a GPU's kernels.
"""

from __future__ import annotations

import os

CPU_XLA_FLAGS = ("--xla_cpu_enable_concurrency_optimized_scheduler=false --xla_cpu_multi_thread_eigen=false "
                 "--xla_cpu_use_xnnpack=false")


def use_cpu_flags() -> None:
    """Set XLA_FLAGS to CPU_XLA_FLAGS unless the caller set XLA_FLAGS; call before jax initialises."""
    os.environ.setdefault("XLA_FLAGS", CPU_XLA_FLAGS)
