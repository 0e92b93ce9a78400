"""One optimized gait (a GaitRecord) and the library file: the contract between the
offline half (CasADi/IPOPT writes them) and the online half (JAX reads them).

Domains: index 0 = left stance, 1 = right stance; each lasts STEP_TIME seconds
and the phase tau = (t - t_impact) / STEP_TIME runs over [0, 1]. Coordinates of a
domain are relative to its stance foot: the stance sole is at the origin with
zero yaw (world-aligned axes).

GaitRecord arrays (coefficients are degree-6 Bézier in tau, 7 coefficients):
    alpha  (2, 9, 7)   desired outputs y^d, in spec.OUTPUT_NAMES order [rad or m]
    ddq    (2, 22, 7)  nominal generalized accelerations qacc* (MuJoCo qvel space) [m/s^2, rad/s^2]
    p_xy   (2, 2, 7)   pelvis x, y position relative to the stance foot [m]
    v_xy   (2, 2, 7)   pelvis x, y world velocity [m/s]
    u      (2, 10, 7)  nominal motor torques (motor side, actuator order) [N m]
    lam    (2, 7, 7)   nominal constraint wrench [achilles L, achilles R, sole fx, fy, fz, my, mz] [N, N m]
    x0     (2, 45)     initial state (qpos 23, qvel 22) of each domain
    t      (2, N)      node times [s]; qpos (2, N, 23), qvel (2, N, 22), qacc (2, N, 22),
                       ctrl (2, N, 10), wrench (2, N, 7): the full trajectory at the nodes
plus scalars vx, vy [m/s] and the solver's account in `stats`.

The library file (.npz) stacks the arrays of all gaits with leading (n_vx, n_vy)
axes, adds `solved` (n_vx, n_vy) and per-gait solver statistics, and a JSON
`meta` string: format version, grid axes, degree, step time, cost weights, the
model file's sha256 and the code version. Writes are atomic (temp file + rename).

Certificates (`hzd gaits certify`, hzd_jax.lab.certify; optional: a library without them loads and
works the same) are the arrays CERT_ARRAYS, each (n_vx, n_vy), NaN (or "") where not computed, plus
meta["certificates"] (settings, counts, eigenvalues, date, code version of the certification).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from ..errors import GaitFileError

FORMAT_VERSION = 1
STEP_TIME = 0.4  # [s] paper Table I
DEGREE = 6
COEF_FIELDS = ("alpha", "ddq", "p_xy", "v_xy", "u", "lam")
COEF_SHAPES = {"alpha": (2, 9, 7), "ddq": (2, 22, 7), "p_xy": (2, 2, 7), "v_xy": (2, 2, 7), "u": (2, 10, 7), "lam": (2, 7, 7)}
TRAJ_FIELDS = ("t", "qpos", "qvel", "qacc", "ctrl", "wrench")
STAT_KEYS = ("success", "status", "iterations", "objective", "seconds", "max_constraint_violation",
             "regression_error_ddq", "dynamics_residual_mujoco")

#: Certificate arrays (n_vx, n_vy) a library file may carry: name -> meaning [unit].
CERT_ARRAYS = {
    "cert_nlp_status": "IPOPT status of the solve that produced the gait (str)",
    "cert_id_residual_coef": "mj_inverse residual of the coefficients at each domain's start [fraction of the torque limit]",
    "cert_smooth_deviation": "coefficient deviation from the neighbours' interpolation [neighbour steps]",
    "cert_smooth_objective_deviation": "objective deviation from the neighbours' mean [relative]",
    "cert_survived": "closed loop walked the whole run (1/0)",
    "cert_velocity_error": "closed loop: max step-averaged velocity error after 3 s [m/s]",
    "cert_output_rms": "closed loop: RMS output tracking error [rad or m]",
    "cert_tau_peak": "closed loop: peak joint torque over the motors [N m]",
    "cert_spectral_radius": "spectral radius of the stride (Poincare) map [-]",
    "cert_spectral_radius_fixed_timing": "the same without the impact-timing term (impact at the nominal control step) [-]",
    "cert_spectral_radius_plain": "the same from central differences of the unforced closed loop (impact where its guard fires) [-]",
    "cert_stability_valid": "the stride map's linearization is trusted: leak, restart and fixed-point residuals within bounds (1/0)",
    "cert_fixed_point_residual": "distance of the closed loop's last two left-stance section states (reduced coordinates)",
    "cert_poincare_leak": "part of the perturbed images outside the reduced coordinates (root-sum-square, relative)",
    "cert_restart_residual": "unperturbed one-step restart against the recorded next section state (reduced coordinates)",
    "cert_decay_rate": "per-stride decay of random perturbations of the closed loop (the nonlinear oracle) [-]",
    "cert_decay_valid": "1 where every perturbed closed loop of the decay oracle reached every section [-]",
}


@dataclasses.dataclass
class GaitRecord:
    vx: float
    vy: float
    alpha: np.ndarray
    ddq: np.ndarray
    p_xy: np.ndarray
    v_xy: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    x0: np.ndarray
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    ctrl: np.ndarray
    wrench: np.ndarray
    stats: dict
    meta: dict

    def validate(self, where: str = "gait") -> None:
        for k, shp in COEF_SHAPES.items():
            a = getattr(self, k)
            if a.shape != shp:
                raise GaitFileError(f"{where}: field {k!r} has shape {a.shape}, expected {shp}")
        if self.x0.shape != (2, 45):
            raise GaitFileError(f"{where}: field 'x0' has shape {self.x0.shape}, expected (2, 45)")

    def save(self, path: str | Path) -> Path:
        self.validate(str(path))
        arrays = {k: np.asarray(getattr(self, k)) for k in COEF_FIELDS + ("x0",) + TRAJ_FIELDS}
        arrays["vx"], arrays["vy"] = np.float64(self.vx), np.float64(self.vy)
        arrays["stats"] = np.array(json.dumps(self.stats, default=float))
        arrays["meta"] = np.array(json.dumps(self.meta, default=float))
        return atomic_savez(path, arrays)

    @classmethod
    def load(cls, path: str | Path) -> "GaitRecord":
        path = Path(path)
        z = open_npz(path)
        with z:
            missing = [k for k in COEF_FIELDS + ("x0",) + TRAJ_FIELDS + ("vx", "vy", "stats", "meta") if k not in z.files]
            if missing:
                raise GaitFileError(f"{path}: not a gait file: missing arrays {missing}")
            a = _read_arrays(z, path)
        try:
            kw = {k: a[k] for k in COEF_FIELDS + ("x0",) + TRAJ_FIELDS}
            rec = cls(vx=float(a["vx"]), vy=float(a["vy"]), stats=json.loads(str(a["stats"])),
                      meta=json.loads(str(a["meta"])), **kw)
        except (TypeError, ValueError) as e:
            raise GaitFileError(f"{path}: not a gait file: {' '.join(str(e).split())}") from e
        rec.validate(str(path))
        for k in COEF_FIELDS + ("x0",):
            if not np.issubdtype(np.asarray(getattr(rec, k)).dtype, np.floating):
                raise GaitFileError(f"{path}: field {k!r} has dtype {getattr(rec, k).dtype}, expected floating point")
            if not np.all(np.isfinite(getattr(rec, k))):
                raise GaitFileError(f"{path}: field {k!r} holds non-finite values (NaN or inf), expected finite numbers")
        if not (np.isfinite(rec.vx) and np.isfinite(rec.vy)):
            raise GaitFileError(f"{path}: speed ({rec.vx}, {rec.vy}) is not finite")
        return rec


def open_npz(path: Path):
    """np.load of a .npz, or GaitFileError naming the file (missing, empty, truncated, not a zip)."""
    if not path.exists():
        raise GaitFileError(f"gait file not found: {path}")
    if path.is_dir():
        raise GaitFileError(f"{path}: is a folder, expected a gait or library file (.npz)")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 (BadZipFile, EOFError, OSError, ValueError: all mean "not an .npz")
        raise GaitFileError(f"{path}: not a readable .npz file ({type(e).__name__}: {' '.join(str(e).split()) or 'empty'})") from e
    if not hasattr(z, "files"):  # a bare .npy
        raise GaitFileError(f"{path}: a single NumPy array, expected a gait or library file (.npz)")
    return z


def _read_arrays(z, path: Path, keys=None) -> dict:
    """All (or the named) arrays of an open .npz; a corrupted member (bad CRC, truncation) is a GaitFileError."""
    out = {}
    for k in (z.files if keys is None else keys):
        try:
            out[k] = z[k]
        except Exception as e:  # noqa: BLE001 (zipfile.BadZipFile, zlib.error, ValueError, EOFError)
            raise GaitFileError(f"{path}: array {k!r} is corrupted ({type(e).__name__}: {' '.join(str(e).split())})") from e
    return out


def atomic_savez(path: str | Path, arrays: dict) -> Path:
    """np.savez to path atomically (a crash leaves the old file or none, never half a file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # no .part left behind (a full disk, a folder in the way, Ctrl-C)
        tmp.unlink(missing_ok=True)
        raise
    return path


# ----------------------------------------------------------------------------
# The library file
# ----------------------------------------------------------------------------
def save_library(path: str | Path, vx_axis, vy_axis, records: dict, meta: dict) -> Path:
    """Write a library file from records {(i, j): GaitRecord} on the grid (vx_axis[i], vy_axis[j]).

    Unsolved grid points are stored as NaN with solved = False.
    """
    vx_axis, vy_axis = np.asarray(vx_axis, float), np.asarray(vy_axis, float)
    n, m = len(vx_axis), len(vy_axis)
    arrays = {k: np.full((n, m) + shp, np.nan) for k, shp in COEF_SHAPES.items()}
    arrays["x0"] = np.full((n, m, 2, 45), np.nan)
    solved = np.zeros((n, m), bool)
    stats = {k: np.full((n, m), np.nan) for k in STAT_KEYS}
    for (i, j), r in records.items():
        if r is None:
            continue
        for k in COEF_FIELDS + ("x0",):
            arrays[k][i, j] = getattr(r, k)
        solved[i, j] = bool(r.stats.get("success", False))
        for k in STAT_KEYS:
            v = r.stats.get(k)
            if v is not None and not isinstance(v, str):
                stats[k][i, j] = float(v)
    arrays.update({f"stat_{k}": v for k, v in stats.items()})
    arrays["solved"] = solved
    arrays["vx_axis"], arrays["vy_axis"] = vx_axis, vy_axis
    full_meta = {"format_version": FORMAT_VERSION, "degree": DEGREE, "step_time": STEP_TIME,
                 "vx_axis": vx_axis.tolist(), "vy_axis": vy_axis.tolist(), **meta}
    arrays["meta"] = np.array(json.dumps(full_meta, default=float))
    return atomic_savez(path, arrays)


def load_library_arrays(path: str | Path, model_hash: str | None = None) -> tuple[dict, dict]:
    """(arrays, meta) of a library file; refuses another format version or another model, and a file
    whose arrays do not fit its grid and degree (shape, dtype, finite solved gaits, axes)."""
    path = Path(path)
    z = open_npz(path)
    with z:
        if "meta" not in z.files:
            raise GaitFileError(f"{path}: not a gait library (no 'meta' array)")
        try:
            meta = json.loads(str(_read_arrays(z, path, ["meta"])["meta"]))
        except json.JSONDecodeError as e:
            raise GaitFileError(f"{path}: not a gait library (unreadable 'meta': {e})") from e
        if not isinstance(meta, dict):
            raise GaitFileError(f"{path}: not a gait library ('meta' is not a JSON object)")
        if meta.get("format_version") != FORMAT_VERSION:
            raise GaitFileError(f"{path}: library format version {meta.get('format_version')!r}, expected {FORMAT_VERSION}")
        if model_hash is not None and meta.get("model_hash") != model_hash:
            raise GaitFileError(
                f"{path}: library was built for model {str(meta.get('model_hash'))[:12]}..., "
                f"but the loaded model is {model_hash[:12]}...: rebuild the library for this model")
        need = COEF_FIELDS + ("x0", "solved", "vx_axis", "vy_axis")
        missing = [k for k in need if k not in z.files]
        if missing:
            raise GaitFileError(f"{path}: missing arrays {missing}")
        arrays = _read_arrays(z, path, [k for k in z.files if k != "meta"])
    check_library_arrays(arrays, meta, str(path))
    return arrays, meta


def check_library_arrays(arrays: dict, meta: dict, where: str) -> None:
    """GaitFileError naming `where` unless the arrays fit the grid axes and the degree: 1-D finite
    increasing axes equal to meta's, `solved` a bool (n_vx, n_vy), every coefficient array of shape
    (n_vx, n_vy) + COEF_SHAPES[k] in floating point, finite wherever the gait is solved."""
    if meta.get("degree", DEGREE) != DEGREE:
        raise GaitFileError(f"{where}: Bezier degree {meta.get('degree')!r}, expected {DEGREE}")
    axes = {}
    for name in ("vx_axis", "vy_axis"):
        a = np.asarray(arrays[name])
        if a.ndim != 1 or len(a) < 1 or not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
            raise GaitFileError(f"{where}: grid axis {name!r} is {a.tolist()!r}, expected a non-empty 1-D list of finite speeds")
        if len(a) > 1 and not np.all(np.diff(a) > 0):
            raise GaitFileError(f"{where}: grid axis {name!r} is {a.tolist()}, expected increasing speeds")
        if name in meta and (len(meta[name]) != len(a) or not np.allclose(meta[name], a, atol=1e-9)):
            raise GaitFileError(f"{where}: grid axis {name!r} is {a.tolist()} but the file's meta says {meta[name]}")
        axes[name] = a
    grid = (len(axes["vx_axis"]), len(axes["vy_axis"]))
    solved = np.asarray(arrays["solved"])
    if solved.shape != grid or solved.dtype != bool:
        raise GaitFileError(f"{where}: array 'solved' has shape {solved.shape} and dtype {solved.dtype}, "
                            f"expected bool of shape {grid} (the grid axes' lengths)")
    for k, shp in list(COEF_SHAPES.items()) + [("x0", (2, 45))]:
        a = np.asarray(arrays[k])
        if a.shape != grid + shp:
            raise GaitFileError(f"{where}: array {k!r} has shape {a.shape}, expected {grid + shp} "
                                f"(grid {grid}, degree {DEGREE})")
        if not np.issubdtype(a.dtype, np.floating):
            raise GaitFileError(f"{where}: array {k!r} has dtype {a.dtype}, expected floating point")
        bad = solved & ~np.isfinite(a).reshape(grid + (-1,)).all(axis=-1)
        if bad.any():
            i, j = (int(x[0]) for x in np.nonzero(bad))
            raise GaitFileError(f"{where}: array {k!r} holds NaN or inf for the solved gait at (vx, vy) = "
                                f"({axes['vx_axis'][i]:g}, {axes['vy_axis'][j]:g}), expected finite numbers")
    for k, a in arrays.items():
        if k.startswith("stat_") and np.asarray(a).shape != grid:
            raise GaitFileError(f"{where}: array {k!r} has shape {np.asarray(a).shape}, expected {grid}")
