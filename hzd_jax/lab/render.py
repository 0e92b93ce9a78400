"""Headless rendering of stored rollouts with mujoco.Renderer: a GIF and a tile strip (paper Fig. 8).

mujoco picks its OpenGL backend from MUJOCO_GL when it is first imported (and fails to
import at all if MUJOCO_GL names a backend whose library is missing), so nothing sets it
globally: `render_rollout` renders in this process when mujoco already runs on a headless
backend, else in a child process with MUJOCO_GL=egl, then osmesa, and raises RenderError
with each backend's message if no context can be made.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import plant

WHICH = ("worst", "median", "best")


class RenderError(RuntimeError):
    """No OpenGL context (the message says which backend failed and why)."""


def load_trajectory(run_dir: Path, which: str) -> dict:
    path = Path(run_dir) / "trajectories.npz"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no stored trajectories (run `hzd sweep` first)")
    if which not in WHICH:
        raise ValueError(f"--which {which!r}: expected one of {list(WHICH)}")
    z = np.load(path)
    return {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(which + "/")}


def scene_for(run_dir: Path, rollout: int):
    """The MjModel of a rollout's scene with its terrain geometry (and plant fields) applied."""
    from .config import from_dict
    from .sweep import samples

    cfg = from_dict(json.loads((Path(run_dir) / "config.json").read_text()), str(Path(run_dir) / "config.json"))
    p = samples(cfg)[rollout]
    group = plant.GROUPS[p["terrain.kind"]]
    m = plant.scene_model(group)
    fields = plant.randomize(m, group, [p])
    import mujoco

    for f, v in fields.items():
        getattr(m, f)[...] = v[0]
    mujoco.mj_setConst(m, mujoco.MjData(m))  # MuJoCo C poses static geoms (floor, step) here
    return m, p, cfg


def render_rollout(run_dir: str | Path, which: str = "worst", width: int = 320, height: int = 240,
                   fps: float = 25.0, n_tiles: int = 6) -> dict:
    """Write RUN_DIR/render/<which>.gif and <which>_tiles.png; returns their paths and facts.

    Renders in this process when mujoco was imported here with a headless backend (egl,
    osmesa) or a display is available; otherwise (e.g. glfw chosen without a display, whose
    failed context creation can abort the process) in a child process with MUJOCO_GL=egl,
    then osmesa.
    """
    import os
    import subprocess
    import sys

    from .rundir import check_finished

    check_finished(run_dir, "trajectories")  # before any backend is tried: their errors would hide this
    if which not in WHICH:
        raise ValueError(f"--which {which!r}: expected one of {list(WHICH)}")
    import mujoco.gl_context

    backend = mujoco.gl_context.GLContext.__module__.rsplit(".", 1)[-1]
    errors = []
    if backend in ("egl", "osmesa") or os.environ.get("DISPLAY"):
        try:
            return _render(run_dir, which, width, height, fps, n_tiles)
        except RenderError as e:
            errors.append(str(e))

    for gl in ("egl", "osmesa"):
        cmd = [sys.executable, "-m", "hzd_jax.lab.render", str(run_dir), which, str(width), str(height), str(fps), str(n_tiles)]
        r = subprocess.run(cmd, env={**os.environ, "MUJOCO_GL": gl}, capture_output=True, text=True, timeout=600)
        if r.returncode == 0:
            return json.loads(r.stdout.strip().splitlines()[-1])
        errors.append(f"MUJOCO_GL={gl}: " + (r.stderr.strip().splitlines() or ["failed"])[-1])
    raise RenderError("; ".join(errors))


def _render(run_dir, which, width, height, fps, n_tiles) -> dict:
    import mujoco

    run_dir = Path(run_dir)
    tr = load_trajectory(run_dir, which)
    rid = int(tr["rollout"])
    m, p, cfg = scene_for(run_dir, rid)
    qpos = tr["qpos"]
    every = max(1, int(round(cfg.record_hz / fps)))
    d = mujoco.MjData(m)
    try:
        r = mujoco.Renderer(m, height, width)
    except Exception as e:  # backend failure: say which and why
        import os

        raise RenderError(f"mujoco.Renderer failed in this process (MUJOCO_GL={os.environ.get('MUJOCO_GL', '(unset)')} "
                          f"when checked now): {e}") from e
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 3.0, -12.0, 90.0
    frames, valid = [], np.isfinite(qpos).all(axis=1)
    last_ok = qpos[0]
    for i in range(0, len(qpos), every):
        q = qpos[i] if valid[i] else last_ok
        last_ok = q
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        cam.lookat[:] = (d.qpos[0], d.qpos[1], 0.6)
        r.update_scene(d, camera=cam)
        frames.append(r.render().copy())
    r.close()
    out = run_dir / "render"
    out.mkdir(exist_ok=True)
    import imageio.v3 as iio

    gif = out / f"{which}.gif"
    tmp = gif.with_name(f".{which}.part.gif")
    iio.imwrite(tmp, np.stack(frames), duration=1000.0 * every / cfg.record_hz, loop=0)  # [ms] per frame: real time
    tmp.replace(gif)
    idx = np.linspace(0, len(frames) - 1, n_tiles).round().astype(int)
    tiles = np.concatenate([frames[i] for i in idx], axis=1)
    tile_path = out / f"{which}_tiles.png"
    iio.imwrite(tile_path, tiles)
    return {"which": which, "rollout": rid, "gif": str(gif), "tiles": str(tile_path), "frames": len(frames),
            "tile_times": [float(i * every / cfg.record_hz) for i in idx], "score": float(tr["score"])}


if __name__ == "__main__":  # child process of render_rollout: python -m hzd_jax.lab.render RUN_DIR WHICH W H FPS N
    import sys

    a = sys.argv[1:]
    print(json.dumps(_render(a[0], a[1], int(a[2]), int(a[3]), float(a[4]), int(a[5]))))
