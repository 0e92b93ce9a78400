"""Locating and loading the project's MJCF files (robot and scenes).

The files live in the repository's `models/` folder and are installed as the
package data `hzd_jax._models`, so they load from a source checkout and after a
plain `pip install .` alike.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROBOT_FILE = "cassie.xml"
SCENES = {"flat": "scene_flat.xml", "rough": "scene_rough.xml", "slope": "scene_slope.xml"}


class ModelFileError(ValueError):
    """A model file is missing or malformed; the message names the file."""


def model_dir() -> Path:
    """Folder holding cassie.xml and the scene files."""
    try:
        d = Path(str(importlib.resources.files("hzd_jax._models")))
        if (d / ROBOT_FILE).exists():
            return d
    except ModuleNotFoundError:
        pass
    # running from a source tree without installation (e.g. PYTHONPATH=. on a GPU machine)
    return Path(__file__).resolve().parents[2] / "models"


def robot_path() -> Path:
    return model_dir() / ROBOT_FILE


def file_hash(path: Path | None = None) -> str:
    """sha256 of the robot MJCF: the identity gait libraries are built against."""
    path = path or robot_path()
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclasses.dataclass(frozen=True)
class Terrain:
    """Parameters of a scene's ground.

    kind: 'flat', 'rough' (heightfield) or 'slope'.
    amplitude: (rough) peak-to-peak height of the bumps [m].
    wavelength: (rough) shortest wavelength of the bumps [m].
    seed: (rough) seed of the random phases.
    slope: (slope) incline about the world y axis [rad]; positive climbs when walking +x.
    friction: sliding friction coefficient of ground and feet [-].
    """

    kind: str = "flat"
    amplitude: float = 0.0
    wavelength: float = 1.0
    seed: int = 0
    slope: float = 0.0
    friction: float = 1.0


def _check_xml(path: Path) -> None:
    if not path.exists():
        raise ModelFileError(f"model file not found: {path}")
    try:
        ET.parse(path)
    except ET.ParseError as e:
        raise ModelFileError(f"model file is not valid XML: {path}: {e}") from e


def load_mjcf(path: Path):
    """Compile an MJCF file with one clear error naming the file."""
    import mujoco

    path = Path(path)
    _check_xml(path)
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise ModelFileError(f"model file could not be compiled: {path}: {e}") from e


def heightfield(nrow: int, ncol: int, size_xy: tuple[float, float], amplitude: float,
                wavelength: float, seed: int) -> np.ndarray:
    """Smooth random terrain, (nrow, ncol) heights in [0, 1] scaled by the hfield's z size.

    A sum of 24 plane waves with random directions and phases (seeded) and
    wavelengths drawn U(wavelength, 4 wavelength); flat within 1 m of the origin
    so the robot starts on level ground.
    """
    rng = np.random.default_rng(seed)
    x = np.linspace(-size_xy[0], size_xy[0], ncol)
    y = np.linspace(-size_xy[1], size_xy[1], nrow)
    X, Y = np.meshgrid(x, y)
    h = np.zeros_like(X)
    for _ in range(24):
        th = rng.uniform(0, 2 * np.pi)  # U(0, 2 pi) direction
        lam = rng.uniform(wavelength, 4 * wavelength)  # U(w, 4w) wavelength [m]
        ph = rng.uniform(0, 2 * np.pi)
        h += np.sin(2 * np.pi * (np.cos(th) * X + np.sin(th) * Y) / lam + ph)
    h -= h.min()
    h /= max(h.max(), 1e-9)
    r = np.hypot(X, Y)
    blend = np.clip((r - 1.0) / 1.0, 0.0, 1.0)
    return (0.5 + (h - 0.5) * blend) if amplitude > 0 else np.zeros_like(h)


def load_model(terrain: Terrain | str = "flat"):
    """The robot in a scene, as a mujoco.MjModel.

    The rough scene's heights are generated here from `terrain` (the file only
    fixes the grid); its ground is shifted so that the terrain's mean height at
    the start is z = 0.
    """
    import mujoco

    if isinstance(terrain, str):
        terrain = Terrain(kind=terrain)
    if terrain.kind not in SCENES:
        raise ValueError(f"unknown terrain kind {terrain.kind!r}; expected one of {sorted(SCENES)}")
    path = model_dir() / SCENES[terrain.kind]
    m = load_mjcf(path)
    set_friction(m, terrain.friction)
    if terrain.kind == "rough":
        hid = 0
        nrow, ncol = m.hfield_nrow[hid], m.hfield_ncol[hid]
        sx, sy, sz, _ = m.hfield_size[hid]
        if terrain.amplitude > sz:
            raise ValueError(f"rough terrain amplitude {terrain.amplitude} m exceeds the hfield's z size {sz} m in {path}")
        h = heightfield(nrow, ncol, (sx, sy), terrain.amplitude, terrain.wavelength, terrain.seed)
        m.hfield_data[:] = (h * terrain.amplitude / sz).reshape(-1)
        gid = int(np.nonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD)[0][0])
        m.geom_pos[gid, 2] = -0.5 * terrain.amplitude  # flat start region at z = 0
    if terrain.kind == "slope":
        gid = m.geom("floor").id
        q = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q, np.array([0.0, 1.0, 0.0]), -terrain.slope)
        m.geom_quat[gid] = q
    if terrain.kind in ("rough", "slope"):
        mujoco.mj_setConst(m, mujoco.MjData(m))  # MuJoCo C reads the moved floor's derived constants
    return m


def set_friction(m, mu: float) -> None:
    """Sliding friction of every colliding geom (feet and ground); MuJoCo takes the max of a pair."""
    if not mu > 0:
        raise ValueError(f"friction must be > 0, got {mu}")
    colliding = (m.geom_contype | m.geom_conaffinity) > 0
    m.geom_friction[colliding, 0] = mu
