"""Guards a sweep passes before it runs: its size against a memory estimate, its commanded speeds against
the gait library's box (the controller clamps its gait selection to the box: a command outside it would
be walked on the edge's gait without a word), and the run directory's provenance (the gait library's sha256 in run.json from the first chunk on, so that a resume after a
kill with another library is refused before it runs anything).

The memory estimate (per rollout, documented constants; deliberately rough, it only has to catch
sizes off by orders of magnitude):
    host:   HOST_BYTES_PER_ROLLOUT for the parameter dict, plan entry and result row of every rollout
    device: per batched slot (chunk_size of them, padded; none for chunk_size 'auto', which fits the
            batch to the free memory itself): the MJX state times DEVICE_STATE_FACTOR
            (XLA temporaries, controller state) plus the recorded frames (nq + nv + nu float32 each)
and a sweep may use at most MEMORY_FRACTION of the host's RAM / the device's memory.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from ..errors import SizeError

HOST_BYTES_PER_ROLLOUT = 2_000  # [B] measured ~0.95 kB per samples() dict (configs/smoke_walk.yaml), x2 for the row
MJX_STATE_BYTES = 20_502  # [B] mjx.put_data of the Cassie model (flat), measured
DEVICE_STATE_FACTOR = 10
FRAME_FLOATS = 23 + 22 + 10  # nq + nv + nu per recorded frame
MEMORY_FRACTION = 0.5


def count_rollouts(cfg) -> int:
    """Rollouts of a config without materialising them: grid points x one-at-a-time cases x random draws."""
    from .sweep import cases

    n = math.prod(len(v) for v in cfg.grid.values()) if cfg.grid else 1
    return n * len(cases(cfg)) * (cfg.random.n if cfg.random else 1)


def host_memory_bytes() -> int:
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def device_memory_bytes() -> int:
    """The first JAX device's memory limit; the host's RAM for a CPU device."""
    try:
        import jax

        stats = jax.devices()[0].memory_stats() or {}
        if stats.get("bytes_limit"):
            return int(stats["bytes_limit"])
    except Exception:  # noqa: BLE001 (no device statistics: fall back to the host)
        pass
    return host_memory_bytes()


def estimate_bytes(cfg, n_rollouts: int | None = None) -> tuple[int, int]:
    """(host bytes, device bytes) a sweep of cfg needs, by the module docstring's estimate."""
    n = count_rollouts(cfg) if n_rollouts is None else n_rollouts
    frames = cfg.duration * cfg.record_hz + 1
    per_slot = MJX_STATE_BYTES * DEVICE_STATE_FACTOR + frames * FRAME_FLOATS * 4
    # chunk_size 'auto' narrows the batch to the device's free memory itself (sweep._Group.choose_batch)
    slots = cfg.chunk_size if isinstance(cfg.chunk_size, int) else 0
    return n * HOST_BYTES_PER_ROLLOUT, int(slots * per_slot)


def check_size(cfg, where: str = "config", host_bytes: int | None = None, device_bytes: int | None = None) -> int:
    """The number of rollouts; SizeError naming `where` when the estimate exceeds MEMORY_FRACTION of memory."""
    n = count_rollouts(cfg)
    need_host, need_dev = estimate_bytes(cfg, n)
    have_host = host_memory_bytes() if host_bytes is None else host_bytes
    have_dev = device_memory_bytes() if device_bytes is None else device_bytes
    gb = 1e9
    if need_host > MEMORY_FRACTION * have_host:
        raise SizeError(f"{where}: {n} rollouts need about {need_host / gb:.1f} GB of host memory "
                        f"({HOST_BYTES_PER_ROLLOUT / 1e3:.0f} kB a rollout), more than {MEMORY_FRACTION:.0%} of "
                        f"this machine's {have_host / gb:.1f} GB; expected a smaller sweep (fewer grid values, "
                        f"factors or random.n), or several sweeps")
    if need_dev > MEMORY_FRACTION * have_dev:
        raise SizeError(f"{where}: key 'chunk_size': {cfg.chunk_size} rollouts per batched call need about "
                        f"{need_dev / gb:.1f} GB of device memory, more than {MEMORY_FRACTION:.0%} of the "
                        f"{have_dev / gb:.1f} GB here; expected a chunk_size of at most "
                        f"{max(int(cfg.chunk_size * MEMORY_FRACTION * have_dev / need_dev), 1)}")
    return n


def record_library(run_dir: Path, lib_path, lib_hash) -> None:
    """run.json with the gait library's file and sha256 (kept with the run's other keys), written before
    the first chunk runs: a resume compares against it, also after a kill -9."""
    from .sweep import atomic_write_json

    f = Path(run_dir) / "run.json"
    prev = json.loads(f.read_text()) if f.exists() else {}
    if prev.get("library_hash") == lib_hash and "library_hash" in prev:
        return
    atomic_write_json(f, {**prev, "library_hash": lib_hash, "library_file": str(lib_path) if lib_path else None})


def _command_key(cfg, axis: str) -> str:
    """The config key that sets command.<axis> (for the error message)."""
    name = f"command.{axis}"
    if cfg.joystick is not None:
        return f"joystick.{axis}"
    for section in ("grid", "factors", "fixed"):
        if name in (getattr(cfg, section) or {}):
            return f"{section}.{name}"
    if cfg.random is not None and name in cfg.random.axes:
        return f"random.axes.{name}"
    return name


def check_commands(cfg, sample_list: list[dict], lib_path, where: str = "config", tol: float = 1e-6) -> None:
    """ConfigError unless every commanded speed (the samples' command.vx/vy, or the joystick's ranges) lies in
    the gait library's box [vx_axis] x [vy_axis]; an axis with a single gait (a single-gait file) is not
    checked (that gait is walked at whatever command)."""
    if lib_path is None:
        return
    import numpy as np

    from ..gaitlib.record import open_npz
    from .config import ConfigError

    with open_npz(Path(lib_path)) as z:
        if "vx_axis" not in z.files:
            return
        box = {"vx": np.asarray(z["vx_axis"], float), "vy": np.asarray(z["vy_axis"], float)}
    for axis, values in box.items():
        lo, hi = float(values.min()), float(values.max())
        if len(values) < 2:
            continue
        if cfg.joystick is not None:
            got = [float(v) for v in getattr(cfg.joystick, axis)]
        else:
            got = [float(p[f"command.{axis}"]) for p in sample_list]
        bad = [v for v in got if not lo - tol <= v <= hi + tol]
        if bad:
            far = max(bad, key=lambda v: max(lo - v, v - hi))
            raise ConfigError(f"{where}: key '{_command_key(cfg, axis)}': commanded speed {axis} = {far:g} m/s is "
                              f"outside the gait library's box {axis} in [{lo:g}, {hi:g}] m/s ({lib_path}); "
                              "expected speeds inside it")
