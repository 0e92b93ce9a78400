"""Running a sweep: sampling the parameters, batched chunked rollouts, atomic per-chunk results, resume.

    summary = run_sweep(load_config("configs/smoke_stand.yaml"), "runs/smoke", resume=False)

RUN_DIR layout:

    config.json          the resolved config (every default filled in)
    run.json             code version, model hash, library file and sha256, versions, device, timings
    manifest.json        chunk plan: chunk id -> scene group, rollout ids
    chunks/chunk_00012.parquet   one row per rollout of the chunk (written atomically, last)
    chunks/traj_00012.npz        trajectories of the chunk's candidates (worst, best, near-median)
    results.parquet      all rows, by rollout id
    trajectories.npz     worst, median and best rollouts' recorded frames

A chunk is finished when its parquet file exists; `resume=True` skips finished
chunks and runs the rest (the plan is a pure function of the config, so chunks
and random draws are the same on every run; a resume also needs the same gait
library file, by sha256, which every row records in `library_hash`). This module
is the sweep's edge: it jits the batched rollout (one compiled function per scene
group and chunk size).
"""

from __future__ import annotations

import dataclasses
import datetime
import itertools
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from .config import MAX_DELAY, PARAMS, SweepConfig, param_spec, resolved
from .plant import GROUPS

#: Candidates kept per chunk for the median choice.
N_MEDIAN_CANDIDATES = 3


# ------------------------------------------------------------------ sampling
def _draw(dist, n: int, rng: np.random.Generator, spec) -> list:
    if dist.dist == "uniform":
        v = rng.uniform(dist.low, dist.high, n)  # U(low, high)
    elif dist.dist == "normal":
        v = rng.normal(dist.mean, dist.std, n)  # N(mean, std^2) truncated to the allowed range
        for _ in range(1000):
            bad = (v <= spec.low if spec.low_open else v < spec.low) | (v > spec.high)
            if not bad.any():
                break
            v[bad] = rng.normal(dist.mean, dist.std, int(bad.sum()))
        else:
            raise ValueError(f"normal({dist.mean}, {dist.std}) draws fall outside {spec.expected()} too often")
    elif dist.dist == "randint":
        v = rng.integers(dist.low, dist.high + 1, n)  # uniform on {low..high}
    else:
        v = [dist.values[i] for i in rng.integers(0, len(dist.values), n)]  # uniform choice
    return [x.item() if hasattr(x, "item") else x for x in v]


def seeds(cfg: SweepConfig) -> dict:
    """Independent seed sequences per use, all from cfg.seed."""
    params, joystick, noise = np.random.SeedSequence(cfg.seed).spawn(3)
    return {"params": params, "joystick": joystick, "noise": int(noise.generate_state(1)[0])}


def cases(cfg: SweepConfig) -> list[tuple[str, dict]]:
    """The one-factor-at-a-time cases [(factor, {parameter: value})]: ('nominal', {}) first, then each
    value of each factor in config order; [('', {})] for a config without factors."""
    if not cfg.factors:
        return [("", {})]
    return [("nominal", {})] + [(k, {k: v}) for k, vs in cfg.factors.items() for v in vs]


def samples(cfg: SweepConfig) -> list[dict]:
    """One dict of every parameter per rollout, in rollout-id order (grid point major, then the
    one-factor-at-a-time case, random draw minor). With factors, each dict also has 'factor'."""
    base = {k: s.default for k, s in PARAMS.items()}
    for k, v in cfg.fixed.items():
        base[k] = param_spec(k, cfg.controller.kind).check(v, f"fixed.{k}")
    names = list(cfg.grid)
    grid = list(itertools.product(*(cfg.grid[k] for k in names))) or [()]
    draws: list[dict] = [{}]
    if cfg.random:
        ss = seeds(cfg)["params"].spawn(len(cfg.random.axes))
        cols = {k: _draw(d, cfg.random.n, np.random.default_rng(s), param_spec(k, cfg.controller.kind))
                for (k, d), s in zip(cfg.random.axes.items(), ss)}
        draws = [{k: cols[k][i] for k in cols} for i in range(cfg.random.n)]
    out = []
    for g in grid:
        for factor, change in cases(cfg):
            for d in draws:
                p = dict(base)
                p.update(zip(names, g))
                p.update(change)
                p.update(d)
                if factor:
                    p["factor"] = factor
                out.append(p)
    return out


def joystick(cfg: SweepConfig, rollout_ids, sample_list) -> np.ndarray:
    """(n, n_seg, 2) command schedules: constant (command.vx, command.vy), or random segments
    vx ~ U(joystick.vx), vy ~ U(joystick.vy) drawn per rollout id (independent of chunking)."""
    hold = cfg.joystick.hold if cfg.joystick else cfg.duration
    n_seg = max(1, int(np.ceil(cfg.duration / hold - 1e-9)))
    out = np.zeros((len(rollout_ids), n_seg, 2), np.float32)
    for i, (rid, p) in enumerate(zip(rollout_ids, sample_list)):
        if cfg.joystick is None:
            out[i, :] = (p["command.vx"], p["command.vy"])
        else:
            rng = np.random.default_rng([seeds(cfg)["joystick"].entropy, int(rid)])
            out[i, :, 0] = rng.uniform(*cfg.joystick.vx, n_seg)  # U(vx_lo, vx_hi) per segment
            out[i, :, 1] = rng.uniform(*cfg.joystick.vy, n_seg)  # U(vy_lo, vy_hi) per segment
    return out


def command_times(cfg: SweepConfig, n_seg: int) -> np.ndarray:
    """(n_seg,) start time of each joystick segment [s] (segment i from i x joystick.hold on)."""
    hold = cfg.joystick.hold if cfg.joystick else cfg.duration
    return (np.arange(n_seg) * hold).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class Chunk:
    """One batched call: chunk id, scene group, rollout ids (len <= chunk_size; padded when run)."""

    id: int
    group: str
    rollouts: tuple[int, ...]


def plan(cfg: SweepConfig, sample_list: list[dict]) -> list[Chunk]:
    """Chunks grouped by scene structure (one compiled rollout per group), in rollout-id order."""
    by_group: dict[str, list[int]] = {}
    for i, p in enumerate(sample_list):
        by_group.setdefault(GROUPS[p["terrain.kind"]], []).append(i)
    chunks = []
    for g, ids in by_group.items():
        for s in range(0, len(ids), cfg.chunk_size):
            chunks.append(Chunk(len(chunks), g, tuple(ids[s:s + cfg.chunk_size])))
    return chunks


# ------------------------------------------------------------------ provenance
def code_version() -> str:
    """`git describe --always --dirty` of the source tree, else the package version."""
    root = Path(__file__).resolve().parents[2]
    try:
        r = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=root,
                           capture_output=True, text=True, timeout=10)
        if r.returncode == 0 and r.stdout.strip():
            return r.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hzd_jax")
    except PackageNotFoundError:
        return "unknown"


def setup_jax() -> str:
    """XLA CPU settings of docs/pitfalls.md, fp32 matmuls at full precision (unless JAX_DEFAULT_MATMUL_PRECISION
    says otherwise) and JAX's persistent compilation cache; returns the cache dir.

    Full precision: on recent NVIDIA GPUs JAX's default runs fp32 matmuls as TF32, which moved
    smoke_walk's fail times against the CPU run by up to 24 ms; 'highest' costs no throughput
    (docs/results.md, "Throughput")."""
    from ..xla_flags import use_cpu_flags

    use_cpu_flags()
    import jax

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    if not os.environ.get("JAX_DEFAULT_MATMUL_PRECISION"):
        jax.config.update("jax_default_matmul_precision", "highest")
    cache = os.environ.get("HZD_JAX_CACHE") or str(Path(__file__).resolve().parents[2] / ".jax_cache")
    try:
        Path(cache).mkdir(parents=True, exist_ok=True)
    except OSError:
        cache = str(Path.home() / ".cache" / "hzd_jax" / "jax")
        Path(cache).mkdir(parents=True, exist_ok=True)
    if not jax.config.jax_compilation_cache_dir:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return jax.config.jax_compilation_cache_dir


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write path atomically (temp file, fsync, os.replace: a kill leaves the old file or the new, never half)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n").encode())


def has_parquet() -> bool:
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def table_path(base: Path) -> Path:
    """The table file for a base path without suffix: Parquet where pyarrow is installed, else .npz
    (e.g. on an offline GPU machine). An existing file of either kind wins (resume across machines)."""
    for ext in (".parquet", ".npz"):
        if base.with_suffix(ext).exists():
            return base.with_suffix(ext)
    return base.with_suffix(".parquet" if has_parquet() else ".npz")


def write_table(path: Path, columns: dict) -> None:
    """One row per rollout, atomically: Parquet (.parquet) or NumPy (.npz)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    if path.suffix == ".npz":
        with open(tmp, "wb") as f:
            np.savez(f, **{k: np.asarray(v) for k, v in columns.items()})
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table(columns), tmp)
    os.replace(tmp, path)


def write_npz(path: Path, arrays: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    os.replace(tmp, path)


def read_table(path: Path) -> dict:
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return {c: t.column(c).to_numpy(zero_copy_only=False) for c in t.column_names}


# ------------------------------------------------------------------ running
class _Group:
    """Compiled batched rollout of one scene group (built lazily, once per run).

    spec: the ControllerSpec (None: built from cfg.controller); randomize: a brax-style plant randomizer
    (see run_sweep) applied on top of the config's plant axes."""

    def __init__(self, cfg: SweepConfig, group: str, record: bool = True, spec=None, randomize=None):
        import jax
        import jax.numpy as jnp
        import mujoco
        from mujoco import mjx

        from ..sim import engine
        from . import controller as ctl
        from . import plant
        from .axes import schema_of_params

        self.cfg, self.group = cfg, group
        self.m = plant.scene_model(group)
        self.ids = plant.scene_ids(self.m)
        self.ctl = spec if spec is not None else ctl.make_controller(cfg.controller, self.m)
        self.schema = schema_of_params(self.ctl.params, self.ctl.element_names)
        self.axes = sorted({k for k in cfg.swept_axes() + list(cfg.fixed) if k.startswith("controller.")})
        self._check_axes()
        self.randomize = randomize
        self.setup = engine.make_setup(self.m, self.ids, cfg.duration, cfg.record_hz, cfg.failure.rule(),
                                       MAX_DELAY, record)
        d = mujoco.MjData(self.m)
        mujoco.mj_resetDataKeyframe(self.m, d, self.m.key("stand").id)
        mujoco.mj_forward(self.m, d)
        self.dx0 = mjx.put_data(self.m, d)
        self.run = engine.make_rollout(self.m, self.setup, self.ctl.controller)
        self.robot_mass = float(self.m.body_mass[self.ids.robot_bodies].sum())
        self._fn = None
        self._jax, self._jnp = jax, jnp
        self.compile_seconds = 0.0

    def _check_axes(self) -> None:
        """The config's controller.* axes against this controller's own params (names and ranges)."""
        from .config import ConfigError

        cfg = self.cfg
        for k in self.axes:
            try:
                a = self.schema.spec(k)
                vals = ([cfg.fixed[k]] if k in cfg.fixed else []) + list(cfg.grid.get(k, ())) + list(cfg.factors.get(k, ()))
                d = cfg.random.axes.get(k) if cfg.random else None
                if d is not None:
                    vals += [getattr(d, f) for f in ("low", "high", "mean") if hasattr(d, f)] + list(getattr(d, "values", ()))
                for v in vals:
                    a.check(v, f"key '{k}'")
            except ValueError as e:
                raise ConfigError(f"controller {self.ctl.name!r}: {e}") from None

    def inputs(self, rids: list[int], sample_list: list[dict], noise_seed: int):
        """(mx, in_axes, dx0 batch, RobotInputs batch, masses) for the given rollouts."""
        jax, jnp = self._jax, self._jnp
        from ..sim import engine
        from . import plant
        from .axes import apply_axes

        ps = [sample_list[r] for r in rids]
        fields = plant.randomize(self.m, self.group, ps)
        mx, in_axes = plant.batched_model(self.m, fields)
        if self.randomize is not None:
            mx, in_axes = plant.merge_randomized(mx, in_axes, self.randomize, rids, noise_seed)
        commands = joystick(self.cfg, rids, ps)
        q0, v0 = self.initial_states(ps, commands)
        dt = self.dx0.qpos.dtype
        dxb = jax.vmap(lambda q, v: self.dx0.replace(qpos=q, qvel=v))(jnp.asarray(q0, dt), jnp.asarray(v0, dt))
        n = len(ps)
        col = lambda k: np.array([p[k] for p in ps], np.float32)  # noqa: E731
        az = np.deg2rad(col("push.direction"))
        force = col("push.force")[:, None] * np.stack([np.cos(az), np.sin(az), np.zeros(n)], axis=1)
        cp = apply_axes(self.ctl.params, self.schema, {k: [p[k] for p in ps] for k in self.axes}, n,
                        scales={"kp": col("gains.kp_scale"), "kd": col("gains.kd_scale")})
        mass = col("plant.mass_scale") * self.robot_mass
        base = jax.random.PRNGKey(noise_seed)
        keys = jax.vmap(lambda r: jax.random.fold_in(base, r))(jnp.asarray(rids, jnp.uint32))
        robot = engine.RobotInputs(
            ctrl_params=cp, commands=jnp.asarray(commands), command_times=jnp.asarray(
                np.broadcast_to(command_times(self.cfg, commands.shape[1]), commands.shape[:2])),
            push_force=jnp.asarray(force, jnp.float32), push_time=jnp.asarray(col("push.time")),
            push_phase=jnp.asarray(col("push.phase")), push_duration=jnp.asarray(col("push.duration")),
            qpos_noise=jnp.asarray(col("sensing.qpos_noise")), qvel_noise=jnp.asarray(col("sensing.qvel_noise")),
            delay=jnp.asarray(col("sensing.delay").astype(np.int32)), mass=jnp.asarray(mass), key=keys)
        return mx, in_axes, dxb, robot, mass

    def initial_states(self, ps: list[dict], commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(qpos (n, nq), qvel (n, nv)) start states: the controller's own (ControllerSpec.initial_state
        of each robot's first command, e.g. a gait's x0) or the 'stand' keyframe at rest, raised onto
        the robot's terrain."""
        from . import plant

        n = len(ps)
        if self.ctl.initial_state is None:
            return plant.initial_qpos(self.m, ps), np.zeros((n, self.m.nv))
        cache: dict[tuple, tuple] = {}
        qs, vs = [], []
        for c in commands[:, 0]:
            key = (float(c[0]), float(c[1]))
            if key not in cache:
                cache[key] = self.ctl.initial_state(np.asarray(key))
            qs.append(cache[key][0])
            vs.append(cache[key][1])
        return plant.initial_qpos(self.m, ps, np.stack(qs)), np.stack(vs)

    def __call__(self, mx, in_axes, dxb, robot):
        jax = self._jax
        if self._fn is None:
            t0 = time.perf_counter()
            self._fn = jax.jit(jax.vmap(self.run, in_axes=(in_axes, 0, 0))).lower(mx, dxb, robot).compile()
            self.compile_seconds = time.perf_counter() - t0
        return jax.block_until_ready(self._fn(mx, dxb, robot))


def _chunk_path(run_dir: Path, cid: int, kind: str) -> Path:
    if kind == "table":
        return table_path(run_dir / "chunks" / f"chunk_{cid:05d}")
    return run_dir / "chunks" / f"traj_{cid:05d}.npz"


def _candidates(score: np.ndarray) -> np.ndarray:
    """Indices (into the chunk) of its worst, best and N_MEDIAN_CANDIDATES nearest its median."""
    order = np.argsort(score, kind="stable")
    med = np.argsort(np.abs(score - np.median(score)), kind="stable")[:N_MEDIAN_CANDIDATES]
    return np.unique(np.concatenate([[order[0], order[-1]], med]))


def run_chunk(group: _Group, chunk: Chunk, sample_list: list[dict], cfg: SweepConfig, run_dir: Path,
              noise_seed: int) -> dict:
    """Run one chunk (padded to chunk_size with copies of its last rollout) and write its files."""
    from ..sim import metrics as metrics_mod

    rids = list(chunk.rollouts)
    n_real = len(rids)
    padded = rids + [rids[-1]] * (cfg.chunk_size - n_real)
    mx, in_axes, dxb, robot, mass = group.inputs(padded, sample_list, noise_seed)
    met, traj = group(mx, in_axes, dxb, robot)
    met = {f.name: np.asarray(getattr(met, f.name))[:n_real] for f in dataclasses.fields(met)}
    cols = metrics_mod.finalize(met, cfg.duration, mass[:n_real])
    table = {"rollout": np.asarray(rids, np.int64), "chunk": np.full(n_real, chunk.id, np.int64),
             "group": np.array([chunk.group] * n_real),
             "library_hash": np.array([group.ctl.library_hash or ""] * n_real)}
    for k in PARAMS:
        v = [sample_list[r][k] for r in rids]
        table[k] = np.array(v) if PARAMS[k].choices else np.asarray(v, np.float64)
    for k in group.axes:
        table[k] = np.asarray([sample_list[r][k] for r in rids], np.float64)
    if cfg.factors:
        table["factor"] = np.array([sample_list[r]["factor"] for r in rids])
    table.update(cols)
    cand = _candidates(cols["score"])
    if traj is not None:
        arrays = {"rollout": np.asarray(rids)[cand], "score": cols["score"][cand]}
        for f in traj.__dataclass_fields__:
            if f != "extra":
                arrays[f] = np.asarray(getattr(traj, f))[cand]
        write_npz(_chunk_path(run_dir, chunk.id, "traj"), arrays)
    write_table(_chunk_path(run_dir, chunk.id, "table"), table)  # last: marks the chunk finished
    return table


def library_of(cfg: SweepConfig, check_model: bool = False) -> tuple[Path | None, str | None]:
    """(gait library file, its sha256) of the config's controller; (None, None) if it reads none.
    A missing file (or with check_model, one that does not load or was built for another robot
    model) is a ConfigError naming the key 'controller.library'."""
    if getattr(cfg.controller, "library", None) is None:
        return None, None
    import hashlib

    from .config import ConfigError, resolve_library

    path = resolve_library(cfg.controller.library)
    if not path.is_file():
        raise ConfigError(f"key 'controller.library': gait library file not found: {path} "
                          "(a relative path is relative to the repository root; `hzd sweep --library PATH` overrides it)")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if check_model:
        from ..control.gaits import load_gaits
        from ..model import assets

        try:
            load_gaits(path, assets.file_hash())
        except ValueError as e:
            raise ConfigError(f"key 'controller.library': {e}") from None
    return path, digest


def _env() -> dict:
    import jax
    import mujoco

    return {"jax": jax.__version__, "mujoco": mujoco.__version__, "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.devices()], "numpy": np.__version__}


def run_sweep(cfg: SweepConfig, run_dir: str | Path, resume: bool = False, progress: bool = True,
              config_path: str | None = None, controller=None, randomize=None) -> dict:
    """Run (or resume) a sweep into run_dir; returns the summary (rollouts, survival_rate, seconds, results, ...).

    controller: a ControllerSpec (hzd_jax.interface) to run instead of the config's `controller`
        section (whose kind then only selects which checks the config gets); its params' array
        fields are the `controller.*` axes. Its name is stored with the run.
    randomize: a plant randomizer of the brax form `randomize(model, keys) -> (batched_model, in_axes)`
        (hzd_jax.lab.plant.merge_randomized), applied on top of the config's plant axes."""
    t_start = time.perf_counter()
    run_dir = Path(run_dir)
    res_cfg = resolved(cfg)
    if controller is not None:
        res_cfg["controller_override"] = controller.name
    cfg_file = run_dir / "config.json"
    cache_dir = setup_jax()  # before the library check below first uses JAX
    if controller is None and cfg.controller.kind == "python":
        from .config import ConfigError

        raise ConfigError(f"{config_path or 'SweepConfig'}: key 'controller.kind': 'python' needs the controller "
                          "passed to run_sweep(..., controller=ControllerSpec)")
    if controller is not None:
        lib_path = Path(controller.library_path) if controller.library_path else None
        lib_hash = controller.library_hash
    else:
        try:
            lib_path, lib_hash = library_of(cfg, check_model=True)  # before anything is written
        except ValueError as e:
            raise type(e)(f"{config_path}: {e}" if config_path else str(e)) from None
    from .limits import check_size, record_library

    check_size(cfg, config_path or "config")  # before samples() allocates a dict per rollout
    if run_dir.exists() and any(run_dir.iterdir()):
        if not resume:
            raise ValueError(f"run directory {run_dir} is not empty; pass --resume to continue it or choose another --out")
        if not cfg_file.exists():
            raise ValueError(f"{cfg_file}: missing; {run_dir} is not a sweep run directory")
        old = json.loads(cfg_file.read_text())
        if old != res_cfg:
            diff = sorted(k for k in set(old) | set(res_cfg) if old.get(k) != res_cfg.get(k))
            raise ValueError(f"{cfg_file}: the stored config differs from the given one in keys {diff}; "
                             "resume needs the same config")
        run_file = run_dir / "run.json"
        old_hash = json.loads(run_file.read_text()).get("library_hash") if run_file.exists() else None
        if old_hash is not None and old_hash != lib_hash:
            raise ValueError(f"{lib_path}: the gait library changed since this run started (sha256 {old_hash[:12]}... "
                             f"then, {str(lib_hash)[:12]}... now); resume needs the same library file")
    (run_dir / "chunks").mkdir(parents=True, exist_ok=True)
    from ..model import assets

    sample_list = samples(cfg)
    chunks = plan(cfg, sample_list)
    noise_seed = seeds(cfg)["noise"]
    atomic_write_json(cfg_file, res_cfg)
    atomic_write_json(run_dir / "manifest.json", {
        "n_rollouts": len(sample_list), "chunk_size": cfg.chunk_size,
        "chunks": [{"id": c.id, "group": c.group, "rollouts": list(c.rollouts)} for c in chunks]})
    record_library(run_dir, lib_path, lib_hash)  # a resume after a kill compares against it
    groups: dict[str, _Group] = {}
    todo = [c for c in chunks if not _chunk_path(run_dir, c.id, "table").exists()]
    skipped = len(chunks) - len(todo)
    n_todo = sum(len(c.rollouts) for c in todo)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(sample_list), initial=len(sample_list) - n_todo, unit="rollout", desc=cfg.name)
    t_run, n_run, compile_s = 0.0, 0, {}
    for c in todo:
        if c.group not in groups:
            groups[c.group] = _Group(cfg, c.group, spec=controller, randomize=randomize)
            if groups[c.group].ctl.library_hash != lib_hash:
                raise ValueError(f"{lib_path}: the gait library changed while the sweep started "
                                 f"(sha256 {str(lib_hash)[:12]}... at the start, "
                                 f"{str(groups[c.group].ctl.library_hash)[:12]}... when loaded); run again")
        t0 = time.perf_counter()
        run_chunk(groups[c.group], c, sample_list, cfg, run_dir, noise_seed)
        dt = time.perf_counter() - t0
        g = groups[c.group]
        if c.group not in compile_s:
            compile_s[c.group] = g.compile_seconds
            dt -= g.compile_seconds
        t_run += dt
        n_run += len(c.rollouts)
        if bar is not None:
            bar.update(len(c.rollouts))
            bar.set_postfix({"rollouts/s": f"{n_run / max(t_run, 1e-9):.2f}"})
    if bar is not None:
        bar.close()
    # ---- gather
    parts = [read_table(_chunk_path(run_dir, c.id, "table")) for c in chunks]
    for part in parts:  # chunks written before rows recorded the library (stand runs): none
        part.setdefault("library_hash", np.array([""] * len(part["rollout"])))
    table = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    order = np.argsort(table["rollout"], kind="stable")
    table = {k: v[order] for k, v in table.items()}
    stored = set(table["library_hash"].tolist()) if "library_hash" in table else {lib_hash or ""}
    if stored != {lib_hash or ""}:
        raise ValueError(f"{run_dir}: chunks were run with different gait libraries (sha256 {sorted(stored)}); "
                           "rerun the sweep into a new directory")
    results = table_path(run_dir / "results")
    write_table(results, table)
    chosen = gather_trajectories(run_dir, chunks, table)
    n_ctrl = round(cfg.duration * 1000)
    seconds = time.perf_counter() - t_start
    survival = float(np.mean(table["survived"]))
    causes = {k: int(v) for k, v in zip(*np.unique(table["cause"], return_counts=True))}
    summary = {
        "rollouts": int(len(table["rollout"])), "survival_rate": survival, "seconds": seconds,
        "results": str(results), "run_dir": str(run_dir),
        "chunks": len(chunks), "chunks_run": len(todo), "chunks_skipped": skipped,
        "rollouts_run": n_run, "compile_seconds": compile_s, "run_seconds": t_run,
        "rollouts_per_s": n_run / t_run if t_run > 0 else None,
        "physics_steps_per_s": n_run * n_ctrl * 2 / t_run if t_run > 0 else None,
        "causes": causes, "nan_rollouts": int(np.sum(table["nan"])), "trajectories": chosen,
    }
    prev = json.loads((run_dir / "run.json").read_text()) if (run_dir / "run.json").exists() else {}
    atomic_write_json(run_dir / "run.json", {
        "name": cfg.name, "config_file": config_path, "code_version": code_version(),
        "model_hash": assets.file_hash(), "library_hash": lib_hash,
        "controller": controller.name if controller is not None else cfg.controller.kind,
        "library_file": str(lib_path) if lib_path else None,
        "env": _env(), "compilation_cache": cache_dir,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "sessions": prev.get("sessions", []) + [summary]})
    return summary


def gather_trajectories(run_dir: Path, chunks: list[Chunk], table: dict) -> dict:
    """trajectories.npz with the global worst and best rollouts and the stored candidate nearest the
    median score (exact when the median rollout was a chunk candidate). Returns {which: rollout id}."""
    files = [_chunk_path(run_dir, c.id, "traj") for c in chunks]
    files = [f for f in files if f.exists()]
    if not files:
        return {}
    cands = [dict(np.load(f)) for f in files]
    cat = {k: np.concatenate([c[k] for c in cands]) for k in cands[0]}
    score = cat["score"]
    med = float(np.median(table["score"]))
    pick = {"worst": int(np.argmin(score)), "best": int(np.argmax(score)),
            "median": int(np.argmin(np.abs(score - med)))}
    out = {}
    for which, i in pick.items():
        for k, v in cat.items():
            out[f"{which}/{k}"] = v[i]
    write_npz(run_dir / "trajectories.npz", out)
    return {w: int(cat["rollout"][i]) for w, i in pick.items()}
