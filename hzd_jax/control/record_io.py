"""Saving a recorded rollout (one robot) to .npz, atomically, with its summary as JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..gaitlib.record import atomic_savez


def save_record(path: str | Path, rec, summary: dict) -> Path:
    """Write rec (a rollout Record of NumPy arrays) as flat arrays 'qpos', 'info.y', ... plus 'summary'."""
    flat = {}
    for k in ("t", "qpos", "qvel", "ctrl", "command", "alive"):
        flat[k] = np.asarray(getattr(rec, k))
    for f in type(rec.info).__dataclass_fields__:
        flat[f"info.{f}"] = np.asarray(getattr(rec.info, f))
    flat["summary"] = np.array(json.dumps(summary, default=float))
    return atomic_savez(path, flat)


def load_record(path: str | Path) -> tuple[dict, dict]:
    """(arrays, summary) of a saved record."""
    with np.load(Path(path), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "summary"}
        summary = json.loads(str(z["summary"]))
    return arrays, summary


__all__ = ["save_record", "load_record"]
