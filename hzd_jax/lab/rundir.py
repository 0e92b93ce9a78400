"""What a command reading a sweep's run directory checks first: that it is one, that the sweep
finished (else: how far it got, and that `hzd sweep ... --resume` continues it), and that the file it
needs is there and readable. Failures are RunDirError naming the directory or file."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import RunDirError


def _resume_hint(run_dir: Path) -> str:
    cfg_file = ""
    try:
        cfg_file = json.loads((run_dir / "run.json").read_text()).get("config_file") or ""
    except (OSError, ValueError):
        pass
    return f"`hzd sweep {cfg_file or 'CONFIG'} --out {run_dir} --resume` finishes it"


def check_finished(run_dir: str | Path, need: str = "results") -> Path:
    """run_dir as a Path; RunDirError unless it is a finished sweep run directory holding `need`
    ('results': results.parquet/.npz; 'trajectories': trajectories.npz)."""
    from .sweep import table_path

    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise RunDirError(f"{run_dir}: run directory not found (run `hzd sweep CONFIG --out {run_dir}` first)")
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir}: is a file, expected a run directory of `hzd sweep`")
    if not (run_dir / "config.json").is_file():
        raise RunDirError(f"{run_dir}: not a sweep run directory (no config.json); expected the --out of `hzd sweep`")
    try:
        json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError) as e:
        raise RunDirError(f"{run_dir / 'config.json'}: unreadable ({' '.join(str(e).split())}); "
                          "expected the JSON `hzd sweep` writes") from None
    res = table_path(run_dir / "results")
    if not res.exists():
        done, total = _progress(run_dir)
        raise RunDirError(f"{run_dir}: the sweep did not finish ({done} of {total} chunks written, no results table); "
                          + _resume_hint(run_dir))
    if need == "trajectories" and not (run_dir / "trajectories.npz").exists():
        raise RunDirError(f"{run_dir}: no stored trajectories (trajectories.npz); the sweep stored none to render "
                          "(it is written when the sweep finishes)")
    return run_dir


def _progress(run_dir: Path) -> tuple[int, str]:
    done = len(list((run_dir / "chunks").glob("chunk_*.*"))) if (run_dir / "chunks").is_dir() else 0
    try:
        total = str(len(json.loads((run_dir / "manifest.json").read_text())["chunks"]))
    except (OSError, ValueError, KeyError):
        total = "?"
    return done, total
