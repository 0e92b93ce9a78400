"""The gait library in JAX: bilinear interpolation of all Bézier coefficient arrays
over (vx, vy), and Bézier evaluation with phase derivatives. Jittable and vmappable
over a batch of speeds. No casadi, no MuJoCo.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from . import bezier
from .record import COEF_FIELDS, GaitFileError, load_library_arrays


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class Gait:
    """Coefficients of one (interpolated) gait; each field (2, k, 7) as in GaitRecord.

    alpha (2, 9, 7), ddq (2, 22, 7), p_xy (2, 2, 7), v_xy (2, 2, 7), u (2, 10, 7), lam (2, 7, 7);
    domain index 0 = left stance, 1 = right stance.
    """

    alpha: jax.Array
    ddq: jax.Array
    p_xy: jax.Array
    v_xy: jax.Array
    u: jax.Array
    lam: jax.Array

    def tree_flatten(self):
        return tuple(getattr(self, k) for k in COEF_FIELDS), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls(*children)

    def curve(self, field: str, stance_right, tau):
        """(value, d/dtau, d2/dtau2) of `field` for the stance domain at phase tau (clipped to [0, 1]; a JVP
        through the value has tangent 1 at tau = 0, also for tau rounded to -0 at an impact, 0 above 1)."""
        coef = getattr(self, field)
        c = jnp.where(stance_right, coef[1], coef[0])
        return bezier.evaluate_with_derivatives(c, clip_phase(tau), jnp)


def clip_phase(tau):
    """tau clipped to [0, 1] whose tangent is 1 on [0, 1) (jnp.clip's is 1/2 at tau = 0 and 0 just below it, so
    the JVP of a curve at an impact step, tau = 0 up to rounding, depended on how XLA rounded tau)."""
    lo = tau + jax.lax.stop_gradient(jnp.maximum(tau, 0.0) - tau)
    return jnp.minimum(lo, 1.0)


@dataclasses.dataclass(frozen=True)
class GaitLibrary:
    """All gaits on a uniform (vx, vy) grid.

    coefs: field -> (n_vx, n_vy, 2, k, 7) arrays (pytree leaves)
    vx_axis, vy_axis: (n_vx,), (n_vy,) grid axes [m/s] (static)
    step_time: step duration [s] (static)
    model_hash: sha256 of the MJCF the library was built for (static)
    """

    coefs: dict
    vx_axis: tuple
    vy_axis: tuple
    step_time: float
    model_hash: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.vx_axis), len(self.vy_axis)

    def interpolate(self, vx, vy):
        """(Gait at (vx, vy), clamped) by bilinear interpolation; outside the grid the speed is
        clamped to the grid's box and `clamped` is True."""
        def axis_weights(v, axis):
            a = np.asarray(axis)
            if len(a) == 1:  # a single grid value: any other speed is outside the grid
                return 0, 0, jnp.zeros_like(v, dtype=float), jnp.abs(v - a[0]) > 1e-6
            lo, step = a[0], a[1] - a[0]
            x = (v - lo) / step
            clamped = (x < -1e-6) | (x > len(a) - 1 + 1e-6)
            x = jnp.clip(x, 0.0, len(a) - 1.0)
            i0 = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, len(a) - 2)
            return i0, i0 + 1, x - i0, clamped

        i0, i1, wx, cx = axis_weights(jnp.asarray(vx), self.vx_axis)
        j0, j1, wy, cy = axis_weights(jnp.asarray(vy), self.vy_axis)

        def lerp(c):
            c00, c01, c10, c11 = c[i0, j0], c[i0, j1], c[i1, j0], c[i1, j1]
            return (1 - wx) * ((1 - wy) * c00 + wy * c01) + wx * ((1 - wy) * c10 + wy * c11)

        g = Gait(**{k: lerp(self.coefs[k]) for k in COEF_FIELDS})
        return g, cx | cy


# leaves: the coefficient arrays in sorted-key order (a dict's); the grid axes, step time and model hash
# are static. register_dataclass flattens in C++ (a jitted step flattens the library on every call).
jax.tree_util.register_dataclass(GaitLibrary, data_fields=["coefs"],
                                 meta_fields=["vx_axis", "vy_axis", "step_time", "model_hash"])


def check_uniform(axis: np.ndarray, name: str, where: str) -> None:
    if len(axis) > 1 and not np.allclose(np.diff(axis), axis[1] - axis[0], atol=1e-9):
        raise GaitFileError(f"{where}: grid axis {name} is not uniform: {axis}")


def load_library(path: str | Path, model_hash: str | None = None, dtype=jnp.float32) -> GaitLibrary:
    """Read a library file into a GaitLibrary (float32 by default: the fast path).

    Pass model_hash (hzd_jax.model.assets.file_hash()) to refuse a library built for another model.
    Unsolved grid points are an error: the controller cannot interpolate through NaN.
    """
    arrays, meta = load_library_arrays(path, model_hash)
    vx, vy = np.asarray(arrays["vx_axis"]), np.asarray(arrays["vy_axis"])
    check_uniform(vx, "vx", str(path))
    check_uniform(vy, "vy", str(path))
    solved = np.asarray(arrays["solved"])
    if not solved.all():
        bad = [(float(vx[i]), float(vy[j])) for i, j in zip(*np.nonzero(~solved))]
        raise GaitFileError(f"{path}: {len(bad)} grid points are not solved, e.g. {bad[:5]}")
    coefs = {k: jnp.asarray(arrays[k], dtype=dtype) for k in COEF_FIELDS}
    return GaitLibrary(coefs, tuple(float(v) for v in vx), tuple(float(v) for v in vy),
                       float(meta["step_time"]), str(meta.get("model_hash", "")))


def gaits_dir() -> Path:
    """Folder of the shipped gait libraries (package data hzd_jax._gaits, or the source tree's gaits/)."""
    import importlib.resources

    try:
        d = Path(str(importlib.resources.files("hzd_jax._gaits")))
        if (d / "README.md").exists():
            return d
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parents[2] / "gaits"


DEFAULT_LIBRARY = "cassie_library.npz"


def default_library_path() -> Path:
    """The shipped library, gaits/cassie_library.npz."""
    return gaits_dir() / DEFAULT_LIBRARY
