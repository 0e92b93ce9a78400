"""Reading gaits for the controller: a library file, or a single gait file as a 1 x 1 library."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from ..gaitlib.library import GaitLibrary, load_library
from ..gaitlib.record import COEF_FIELDS, STEP_TIME, GaitFileError, GaitRecord, open_npz, load_library_arrays


def library_from_record(rec: GaitRecord, dtype=jnp.float32) -> GaitLibrary:
    """A 1 x 1 GaitLibrary holding one gait (interpolation is then constant)."""
    coefs = {k: jnp.asarray(np.asarray(getattr(rec, k))[None, None], dtype) for k in COEF_FIELDS}
    return GaitLibrary(coefs, (float(rec.vx),), (float(rec.vy),), float(rec.meta.get("step_time", STEP_TIME)),
                       str(rec.meta.get("model_hash", "")))


def load_gaits(path: str | Path, model_hash: str | None = None, dtype=jnp.float32):
    """(GaitLibrary, x0 (n_vx, n_vy, 2, 45) NumPy) from a library file or a single gait file.

    A single gait file is recognised by its scalar 'vx' (a library has 'vx_axis'). model_hash, when
    given, must match the file's (a single gait's meta['model_hash'] when it has one).
    """
    path = Path(path)
    with open_npz(path) as z:  # a missing, empty or truncated file: GaitFileError naming it
        single = "meta" in z.files and "vx_axis" not in z.files and "vx" in z.files
    if single:
        rec = GaitRecord.load(path)
        mh = rec.meta.get("model_hash")
        if model_hash is not None and mh is not None and mh != model_hash:
            raise GaitFileError(f"{path}: gait was built for model {str(mh)[:12]}..., not {model_hash[:12]}...")
        return library_from_record(rec, dtype), np.asarray(rec.x0)[None, None]
    lib = load_library(path, model_hash, dtype)
    arrays, _ = load_library_arrays(path, model_hash)
    return lib, np.asarray(arrays["x0"])


def nearest_x0(lib: GaitLibrary, x0: np.ndarray, vx: float, vy: float) -> np.ndarray:
    """Initial state (45,) of domain 0 (left stance) of the grid gait nearest to (vx, vy)."""
    i = int(np.argmin(np.abs(np.asarray(lib.vx_axis) - vx)))
    j = int(np.argmin(np.abs(np.asarray(lib.vy_axis) - vy)))
    return np.asarray(x0[i, j, 0], float)


def clip_to_grid(lib: GaitLibrary, v):
    """v (..., 2) [m/s] clipped to the library's speed box: the v_bar_{k-1} a run starts with."""
    import jax.numpy as jnp

    v = jnp.asarray(v)
    lo = jnp.asarray([lib.vx_axis[0], lib.vy_axis[0]], v.dtype)
    hi = jnp.asarray([lib.vx_axis[-1], lib.vy_axis[-1]], v.dtype)
    return jnp.clip(v, lo, hi)


__all__ = ["library_from_record", "load_gaits", "nearest_x0", "clip_to_grid"]
