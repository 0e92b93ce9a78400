"""Shared fixtures. Compiled objects are module/session scoped (compile time dominates CPU tests)."""

from __future__ import annotations

from pathlib import Path

# docs/pitfalls.md: these XLA CPU settings cleared stalls of batched MJX on 2-core machines.
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_cpu_enable_async_dispatch", False)
jax.config.update("jax_compilation_cache_dir", str(Path(__file__).resolve().parents[1] / ".jax_cache"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

SHARED = Path(__file__).resolve().parents[2] / "shared"
URDF = SHARED / "reference" / "cassie_description" / "cassie_v4.urdf"


@pytest.fixture(scope="session")
def mj_model():
    from hzd_jax.model import assets

    return assets.load_model("flat")


@pytest.fixture(scope="session")
def tree(mj_model):
    from hzd_jax.model.tree import tree_from_mjmodel

    return tree_from_mjmodel(mj_model)


@pytest.fixture(scope="session")
def twin(tree):
    from hzd_jax.model.twin import Twin

    return Twin(tree)


def random_states(m, n: int, seed: int = 0, spread: float = 0.3):
    """n random (qpos, qvel): legs around the standing pose +- U(spread), random base pose, N(0, 1) velocities."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = m.key("stand").qpos.copy()
        q[:3] += rng.normal(0, 0.3, 3)
        qu = rng.normal(size=4)
        q[3:7] = qu / np.linalg.norm(qu)
        q[7:] += rng.uniform(-spread, spread, 16)
        out.append((q, rng.normal(0, 1.0, m.nv)))
    return out
