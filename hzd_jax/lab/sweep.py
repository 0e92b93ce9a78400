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
chunks and runs the rest (a resumed run keeps its manifest's chunks; random draws
are keyed by rollout id, so they are the same on every run; a resume also needs
the same gait library file, by sha256, which every row records in `library_hash`).

Scale: `chunk_size: auto` chunks a scene group equally into at most CPU_CHUNK
(CPU) or DEVICE_CHUNK rollouts; a group's batched calls are as wide as its
longest chunk, or narrower where the free device memory (measured footprint of
the compiled program) holds fewer robots. Host preparation of the next chunk and
finishing the last overlap the device work (_Runner); a batch is split over all
local devices (shard_map over a 1-D mesh 'robots'); RayPool runs chunks on the
workers of a Ray cluster. This module is the sweep's edge: it jits the batched
rollout (one compiled function per scene group and batch width).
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


#: Sample key naming the id a rollout's joystick schedule is drawn by (default: its rollout id); the tuner gives
#: every candidate's copy of one perturbation draw the same (common random numbers).
JOYSTICK_DRAW = "joystick.draw"


def joystick(cfg: SweepConfig, rollout_ids, sample_list) -> np.ndarray:
    """(n, n_seg, 2) command schedules: constant (command.vx, command.vy), or random segments
    vx ~ U(joystick.vx), vy ~ U(joystick.vy) drawn per rollout id, or per the sample's JOYSTICK_DRAW where it has
    one (independent of chunking)."""
    hold = cfg.joystick.hold if cfg.joystick else cfg.duration
    n_seg = max(1, int(np.ceil(cfg.duration / hold - 1e-9)))
    out = np.zeros((len(rollout_ids), n_seg, 2), np.float32)
    for i, (rid, p) in enumerate(zip(rollout_ids, sample_list)):
        if cfg.joystick is None:
            out[i, :] = (p["command.vx"], p["command.vy"])
        else:
            rng = np.random.default_rng([seeds(cfg)["joystick"].entropy, int(p.get(JOYSTICK_DRAW, rid))])
            out[i, :, 0] = rng.uniform(*cfg.joystick.vx, n_seg)  # U(vx_lo, vx_hi) per segment
            out[i, :, 1] = rng.uniform(*cfg.joystick.vy, n_seg)  # U(vy_lo, vy_hi) per segment
    return out


def command_times(cfg: SweepConfig, n_seg: int) -> np.ndarray:
    """(n_seg,) start time of each joystick segment [s] (segment i from i x joystick.hold on)."""
    hold = cfg.joystick.hold if cfg.joystick else cfg.duration
    return (np.arange(n_seg) * hold).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class Chunk:
    """One unit of work and of the result files: chunk id, scene group, rollout ids (run in batched calls
    of the group's batch width, the last one padded)."""

    id: int
    group: str
    rollouts: tuple[int, ...]


#: Chunk length of `chunk_size: auto` on a CPU (wider batches gain nothing on a few cores).
CPU_CHUNK = 64
#: Chunk length of `chunk_size: auto` on an accelerator, at most (the closed-loop benchmark's widest batch).
DEVICE_CHUNK = 16384


def auto_chunk() -> int:
    """The chunk length `chunk_size: auto` aims at on this process's backend (CPU_CHUNK or DEVICE_CHUNK)."""
    import jax

    return CPU_CHUNK if jax.default_backend() == "cpu" else DEVICE_CHUNK


def plan(cfg: SweepConfig, sample_list: list[dict], auto_size: int = CPU_CHUNK) -> list[Chunk]:
    """Chunks grouped by scene structure (one compiled rollout per group), in rollout-id order:
    chunk_size rollouts each (the last one shorter), or with `chunk_size: auto` a group's rollouts in
    equal chunks of at most auto_size."""
    by_group: dict[str, list[int]] = {}
    for i, p in enumerate(sample_list):
        by_group.setdefault(GROUPS[p["terrain.kind"]], []).append(i)
    chunks = []
    for g, ids in by_group.items():
        if cfg.chunk_size == "auto":
            parts = np.array_split(np.asarray(ids), -(-len(ids) // max(int(auto_size), 1)))  # lengths differ by <= 1
        else:
            parts = [ids[s:s + cfg.chunk_size] for s in range(0, len(ids), cfg.chunk_size)]
        chunks += [Chunk(len(chunks) + i, g, tuple(int(r) for r in p)) for i, p in enumerate(parts)]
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
        self._fns: dict[int, object] = {}  # batch width -> compiled batched rollout
        self._jax, self._jnp = jax, jnp
        self.compile_seconds = 0.0
        devs = jax.local_devices()
        self.n_devices = len(devs)
        self.mesh = jax.sharding.Mesh(np.array(devs), ("robots",)) if len(devs) > 1 else None
        self.batch: int | None = None  # lanes of one batched call (choose_batch)
        self.memory: dict = {}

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

    def inputs(self, rids: list[int], sample_list: list[dict], noise_seed: int, width: int | None = None,
               place: bool = True):
        """(mx, in_axes, dx0 batch, RobotInputs batch, masses) for the given rollouts, padded to width
        lanes (default len(rids)) with copies of the last one. place: put the batch on the devices
        (split over them when there are several)."""
        jax, jnp = self._jax, self._jnp
        from ..sim import engine
        from . import plant
        from .axes import apply_axes

        rids = list(rids)
        width = len(rids) if width is None else int(width)
        pad = np.minimum(np.arange(width), len(rids) - 1)
        fields = plant.randomize(self.m, self.group, [sample_list[r] for r in rids])
        fields = {k: v[pad] for k, v in fields.items()}  # padding lanes: copies, not randomized again
        rids = [rids[i] for i in pad]
        ps = [sample_list[r] for r in rids]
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
        if place and self.mesh is not None:
            mx, dxb, robot = jax.device_put((mx, dxb, robot), self._shardings(mx, in_axes))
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

    # ---- devices, compiling, the batch width
    def _specs(self, mx, in_axes):
        """PartitionSpecs of (mx, dx0 batch, robot batch): batched leaves split over the devices' axis
        'robots', the model's shared fields replicated."""
        from jax.sharding import PartitionSpec as P

        leaves, tree = self._jax.tree_util.tree_flatten(mx)
        axes = tree.flatten_up_to(in_axes)
        return tree.unflatten([P() if a is None else P("robots") for a in axes]), P("robots"), P("robots")

    def _shardings(self, mx, in_axes):
        from jax.sharding import NamedSharding

        return self._jax.tree_util.tree_map(lambda p: NamedSharding(self.mesh, p), self._specs(mx, in_axes))

    def abstract_inputs(self, width: int, sample_list: list[dict], noise_seed: int, rid: int):
        """(mx, in_axes, dx0 batch, robot batch) as jax.ShapeDtypeStructs of a width-lane batch (from the
        inputs of rollout rid alone): compiling needs no prepared batch."""
        jax = self._jax
        mx, in_axes, dxb, robot, _ = self.inputs([rid], sample_list, noise_seed, place=False)
        shard = self._shardings(mx, in_axes) if self.mesh is not None else (None, None, None)

        def grow(tree, axes, sh):
            leaves, td = jax.tree_util.tree_flatten(tree)
            ax = td.flatten_up_to(axes) if axes is not None else [0] * len(leaves)
            shs = td.flatten_up_to(sh) if axes is not None and sh is not None else [sh] * len(leaves)
            return td.unflatten([jax.ShapeDtypeStruct(((width,) + x.shape[1:]) if a is not None else x.shape,
                                                      x.dtype, sharding=h, weak_type=getattr(x, "weak_type", False))
                                 for x, a, h in zip(leaves, ax, shs)])

        return grow(mx, in_axes, shard[0]), in_axes, grow(dxb, None, shard[1]), grow(robot, None, shard[2])

    def compiled(self, mx, in_axes, dxb, robot):
        """The compiled batched rollout for the batch width of these inputs (arrays or ShapeDtypeStructs);
        one per width, from the persistent compilation cache when it has it."""
        jax = self._jax
        width = jax.tree_util.tree_leaves(robot)[0].shape[0]
        if width not in self._fns:
            t0 = time.perf_counter()
            fn = jax.vmap(self.run, in_axes=(in_axes, 0, 0))
            if self.mesh is not None:
                from jax.sharding import PartitionSpec as P

                fn = jax.shard_map(fn, mesh=self.mesh, in_specs=self._specs(mx, in_axes), out_specs=P("robots"),
                                   check_vma=False)
            self._fns[width] = jax.jit(fn).lower(mx, dxb, robot).compile()
            self.compile_seconds += time.perf_counter() - t0
        return self._fns[width]

    def choose_batch(self, longest: int, sample_list: list[dict], noise_seed: int, rid: int) -> int:
        """Set and return self.batch, the lanes of one batched call: the longest chunk's length (rounded
        up to a multiple of the device count), or fewer when the device's free memory (free_memory() x
        MEMORY_FRACTION) holds fewer robots, by the footprint of the program compiled at that width
        (memory_analysis: temporaries + twice inputs and outputs, two batches being in flight)."""
        nd = self.n_devices
        up = lambda b: -(-int(b) // nd) * nd  # noqa: E731
        width = up(longest)
        prog = self.compiled(*self.abstract_inputs(width, sample_list, noise_seed, rid))
        need = footprint(prog)
        per_robot = need / (width // nd)
        budget = int(free_memory() * MEMORY_FRACTION)
        fit = max(int(budget // per_robot), 1) * nd
        if fit < width:
            width = up(-(-longest // -(-longest // fit)))  # equal calls of at most `fit`
            self.compiled(*self.abstract_inputs(width, sample_list, noise_seed, rid))
        self.batch = width
        self.memory = {"batch": width, "devices": nd, "bytes_per_robot": int(per_robot), "budget_bytes": budget,
                       "probe_width": up(longest), "probe_bytes": int(need)}
        return width

    def dispatch(self, mx, in_axes, dxb, robot):
        """(Metrics, frames) of a prepared batch, without waiting (JAX dispatch is asynchronous on an accelerator)."""
        return self.compiled(mx, in_axes, dxb, robot)(mx, dxb, robot)

    def __call__(self, mx, in_axes, dxb, robot):
        return self._jax.block_until_ready(self.dispatch(mx, in_axes, dxb, robot))


#: Share of a device's free memory one batched call may plan for (the rest: XLA's own workspace).
MEMORY_FRACTION = 0.8


def footprint(compiled) -> int:
    """Device bytes a compiled batched rollout needs with two batches in flight (the next one's inputs
    and the last one's outputs are alive while it runs): temp + 2 x (arguments + outputs - aliased)."""
    m = compiled.memory_analysis()
    return int(m.temp_size_in_bytes + 2 * (m.argument_size_in_bytes + m.output_size_in_bytes - m.alias_size_in_bytes))


def free_memory() -> int:
    """Free memory of a local device [bytes]: bytes_limit - bytes_in_use on an accelerator (the smallest
    over the local devices), else the host's available RAM shared by the CPU devices."""
    import jax

    devs = jax.local_devices()
    stats = [d.memory_stats() or {} for d in devs]
    if all("bytes_limit" in st for st in stats):
        return min(int(st["bytes_limit"] - st.get("bytes_in_use", 0)) for st in stats)
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // len(devs)


def _chunk_path(run_dir: Path, cid: int, kind: str) -> Path:
    if kind == "table":
        return table_path(run_dir / "chunks" / f"chunk_{cid:05d}")
    return run_dir / "chunks" / f"traj_{cid:05d}.npz"


def _candidates(score: np.ndarray) -> np.ndarray:
    """Indices (into the chunk) of its worst, best and N_MEDIAN_CANDIDATES nearest its median."""
    order = np.argsort(score, kind="stable")
    med = np.argsort(np.abs(score - np.median(score)), kind="stable")[:N_MEDIAN_CANDIDATES]
    return np.unique(np.concatenate([[order[0], order[-1]], med]))


def _chunk_table(group: _Group, chunk: Chunk, sample_list: list[dict], cfg: SweepConfig, met: dict,
                 mass: np.ndarray) -> dict:
    """The results table of a chunk (one row per rollout) from its Metrics (NumPy, one entry per rollout)."""
    from ..sim import metrics as metrics_mod

    rids = list(chunk.rollouts)
    n_real = len(rids)
    cols = metrics_mod.finalize(met, cfg.duration, mass)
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
    return table


def _write_chunk(run_dir: Path, chunk: Chunk, table: dict, traj: dict | None) -> None:
    """A chunk's files, atomically; the table last (it marks the chunk finished)."""
    if traj is not None:
        write_npz(_chunk_path(run_dir, chunk.id, "traj"), traj)
    write_table(_chunk_path(run_dir, chunk.id, "table"), table)


class _Runner:
    """Runs chunks in this process on all its local devices, one compiled rollout per scene group.

    Pipelined: a thread prepares chunk k+1's batches on the host (plant.randomize, mj_setConst,
    RobotInputs) and another finishes chunk k-1 (results, candidates' frames, files) while chunk k
    runs on the devices. Every random draw is keyed by rollout id, so results do not depend on the
    chunks, their batch width or the order they run in."""

    def __init__(self, cfg: SweepConfig, sample_list: list[dict], noise_seed: int, controller=None, randomize=None,
                 lib_hash: str | None = None, lib_path=None, record: bool = True):
        self.cfg, self.samples, self.noise_seed = cfg, sample_list, noise_seed
        self.controller, self.randomize, self.record = controller, randomize, record
        self.lib_hash, self.lib_path = lib_hash, lib_path
        self.groups: dict[str, _Group] = {}
        self.run_seconds = 0.0

    def group(self, name: str) -> _Group:
        if name not in self.groups:
            g = _Group(self.cfg, name, record=self.record, spec=self.controller, randomize=self.randomize)
            if g.ctl.library_hash != self.lib_hash:
                raise ValueError(f"{self.lib_path}: the gait library changed while the sweep started "
                                 f"(sha256 {str(self.lib_hash)[:12]}... at the start, "
                                 f"{str(g.ctl.library_hash)[:12]}... when loaded); run again")
            self.groups[name] = g
        return self.groups[name]

    def compile_seconds(self) -> dict:
        return {k: g.compile_seconds for k, g in self.groups.items()}

    def memory(self) -> dict:
        return {k: g.memory for k, g in self.groups.items()}

    def _prepare(self, g: _Group, chunk: Chunk, width: int) -> list:
        rids = list(chunk.rollouts)
        return [(rids[s:s + width],) + g.inputs(rids[s:s + width], self.samples, self.noise_seed, width)
                for s in range(0, len(rids), width)]

    def _finish(self, g: _Group, chunk: Chunk, batches: list, outs: list) -> tuple[dict, dict | None]:
        jnp = g._jnp
        mets, masses = [], []
        for (rids, *_, mass), (met, _) in zip(batches, outs):
            mets.append({f.name: np.asarray(getattr(met, f.name))[:len(rids)] for f in dataclasses.fields(met)})
            masses.append(mass[:len(rids)])
        met = {k: np.concatenate([m[k] for m in mets]) for k in mets[0]}
        table = _chunk_table(g, chunk, self.samples, self.cfg, met, np.concatenate(masses))
        if outs[0][1] is None:
            return table, None
        cand = _candidates(table["score"])
        traj = {"rollout": np.asarray(chunk.rollouts)[cand], "score": table["score"][cand]}
        width = len(batches[0][0]) if len(batches) > 1 else None
        parts: dict[str, list] = {}
        for j, (_, frames) in enumerate(outs):  # only the candidates' frames leave the device
            lanes = cand if width is None else cand[(cand >= j * width) & (cand < (j + 1) * width)] - j * width
            if len(lanes):
                for f in frames.__dataclass_fields__:
                    if f != "extra":
                        parts.setdefault(f, []).append(np.asarray(getattr(frames, f)[jnp.asarray(lanes)]))
        traj.update({f: np.concatenate(v) for f, v in parts.items()})
        return table, traj

    def run(self, chunks: list[Chunk], finish, progress=None, longest: dict | None = None) -> None:
        """Run the chunks in order; finish(chunk, table, trajectories or None) is called for each, in
        order, in a worker thread; progress(n_rollouts) after each. longest: the longest chunk of each
        group in the whole plan (default: of these chunks), which sets the batch width."""
        from concurrent.futures import ThreadPoolExecutor

        if not chunks:
            return
        longest = dict(longest or longest_chunks(chunks))
        if self.cfg.batch_width is not None:  # a fixed call width: the same rounding whatever the chunks
            longest = {k: int(self.cfg.batch_width) for k in longest}
        t0, c0 = time.perf_counter(), sum(self.compile_seconds().values())
        with ThreadPoolExecutor(1, thread_name_prefix="hzd-prep") as prep, \
                ThreadPoolExecutor(1, thread_name_prefix="hzd-finish") as done:
            def ahead(c):  # the batch width is a guess until the group is compiled (it narrows if memory is short)
                g = self.group(c.group)
                w = g.batch or -(-longest[c.group] // g.n_devices) * g.n_devices
                return w, prep.submit(self._prepare, g, c, w)

            def finished(g, c, batches, outs):
                table, traj = self._finish(g, c, batches, outs)
                finish(c, table, traj)
                if progress is not None:
                    progress(len(c.rollouts))

            nxt, last = ahead(chunks[0]), None
            for i, c in enumerate(chunks):
                g = self.group(c.group)
                if g.batch is None:  # compiles while the first chunk is prepared
                    g.choose_batch(longest[c.group], self.samples, self.noise_seed, c.rollouts[0])
                w, fut = nxt
                batches = fut.result()
                if w != g.batch:
                    batches = self._prepare(g, c, g.batch)
                nxt = ahead(chunks[i + 1]) if i + 1 < len(chunks) else None
                outs = [g.dispatch(*b[1:5]) for b in batches]
                if last is not None:
                    last.result()
                last = done.submit(finished, g, c, batches, outs)
            last.result()
        self.run_seconds += time.perf_counter() - t0 - (sum(self.compile_seconds().values()) - c0)


def longest_chunks(chunks: list[Chunk]) -> dict[str, int]:
    """{group: length of its longest chunk}: the batch width of a group's calls is this one (rounded up
    to a multiple of the device count, narrower only where memory is short), for every chunk of the
    plan, whichever of them run now: float rounding on a CPU depends on the batch width (a resumed run
    gives the same rows; another width agrees to about 1e-6 relative)."""
    out: dict[str, int] = {}
    for c in chunks:
        out[c.group] = max(out.get(c.group, 0), len(c.rollouts))
    return out


def _stored_plan(run_dir: Path, n: int) -> list[Chunk] | None:
    """The chunks of a run directory's manifest.json (None if it has none): a resumed run keeps its
    chunks even where this machine would choose others (chunk_size: auto)."""
    f = run_dir / "manifest.json"
    if not f.exists():
        return None
    m = json.loads(f.read_text())
    chunks = [Chunk(int(c["id"]), str(c["group"]), tuple(int(r) for r in c["rollouts"])) for c in m["chunks"]]
    if m.get("n_rollouts") != n or sorted(r for c in chunks for r in c.rollouts) != list(range(n)):
        raise ValueError(f"{f}: its chunks do not cover the config's {n} rollouts; resume needs the run's own manifest")
    return chunks


def run_chunks(cfg: SweepConfig, sample_list: list[dict], chunks: list[Chunk], run_dir: str | Path | None = None,
               controller=None, randomize=None, lib: tuple = (None, None), pool: "RayPool | None" = None,
               progress=None, record: bool = True, longest: dict | None = None) -> dict:
    """Run chunks of sample_list in this process (all local devices) or on the workers of a RayPool.

    With run_dir, each chunk's files are written into run_dir/chunks by whichever process ran it;
    without, the tables come back. lib: (library file, sha256) every loaded controller must match.
    progress(n) is called with each finished chunk's rollout count; longest: longest_chunks of the whole
    plan (default: of these chunks). Returns {"tables": {chunk id:
    table} (empty with run_dir), "compile_seconds": {group: s}, "run_seconds": s (excluding compiles),
    "memory": {group: batch width and footprint}, "executor": 'local' or 'ray'}."""
    run_dir = Path(run_dir) if run_dir is not None else None
    if pool is not None:
        return pool.run(cfg, sample_list, chunks, run_dir, controller, randomize, lib, progress, record, longest)
    tables: dict[int, dict] = {}

    def finish(c, table, traj):
        if run_dir is not None:
            _write_chunk(run_dir, c, table, traj)
        else:
            tables[c.id] = table

    r = _Runner(cfg, sample_list, seeds(cfg)["noise"], controller, randomize, lib[1], lib[0], record)
    r.run(chunks, finish, progress, longest)
    return {"tables": tables, "compile_seconds": r.compile_seconds(), "run_seconds": r.run_seconds,
            "memory": r.memory(), "executor": "local"}


def run_samples(cfg: SweepConfig, sample_list: list[dict], controller=None, randomize=None,
                ray: "str | RayPool | None" = None, record: bool = False) -> dict:
    """Per-rollout results of any list of parameter dicts (samples(cfg)'s form, every PARAMS key): the
    results table's columns with row i for sample_list[i] (its 'rollout' is i). The tuner's evaluation:
    in this process, or on Ray (an address, 'local', or a RayPool kept across calls: its workers keep
    their compiled rollouts). record=False: no frames (one more compile than a sweep's, less memory)."""
    setup_jax()
    if controller is not None:
        lib = (controller.library_path, controller.library_hash)
    else:
        lib = library_of(cfg, check_model=True)
    pool = RayPool(ray) if isinstance(ray, str) else ray
    try:
        chunks = plan(cfg, sample_list, auto_chunk() if pool is None else pool.chunk_length(len(sample_list)))
        st = run_chunks(cfg, sample_list, chunks, None, controller, randomize, lib, pool, record=record)
    finally:
        if isinstance(ray, str):
            pool.close()
    parts = [st["tables"][c.id] for c in chunks]
    table = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    order = np.argsort(table["rollout"], kind="stable")
    return {k: v[order] for k, v in table.items()}


def eval_batch(g: "_Group", rids: list[int], sample_list: list[dict], noise_seed: int, width: int) -> dict:
    """The finalized per-rollout columns (hzd_jax.sim.metrics.finalize) of rollouts `rids` of one scene
    group, run as one batch padded to `width` lanes on g's compiled rollout (the tuner's evaluation).
    They depend on the rollouts and the width only, not on the process that runs them."""
    from ..sim.metrics import finalize

    mx, in_axes, dxb, robot, mass = g.inputs(rids, sample_list, noise_seed, width)
    met, _ = g(mx, in_axes, dxb, robot)
    n = len(rids)
    met = {f.name: np.asarray(getattr(met, f.name))[:n] for f in dataclasses.fields(met)}
    return finalize(met, float(g.cfg.duration), mass[:n])


class EvalWorker:
    """The tuner's evaluation (in this process, or as a Ray actor of RayPool.evaluate): eval_batch on its
    devices, one compiled rollout per (scene group, width, horizon) kept between calls (an iteration's
    draws change, the program does not)."""

    def __init__(self, controller=None):
        setup_jax()
        self.controller, self.groups = controller, {}

    def compile_seconds(self) -> float:
        return sum(g.compile_seconds for g in self.groups.values())

    def run(self, cfg, group, rids, sample_list, noise_seed, width):
        key = (group, int(width), float(cfg.duration))
        if key not in self.groups:
            self.groups[key] = _Group(cfg.model_copy(update={"chunk_size": int(width)}), group, record=False,
                                      spec=self.controller)
        g = self.groups[key]
        g.cfg = cfg  # this call's draws (seed, joystick) with the compiled program of its shape
        return eval_batch(g, rids, sample_list, noise_seed, width)


# ------------------------------------------------------------------ Ray
def ray_runtime_env(local: bool) -> dict:
    """Ray runtime_env of the sweep workers: this process's XLA / JAX settings; on a local runtime also
    this checkout on PYTHONPATH (a cluster's nodes have the package installed)."""
    from ..xla_flags import CPU_XLA_FLAGS

    env = {"XLA_FLAGS": os.environ.get("XLA_FLAGS", CPU_XLA_FLAGS)}
    for k in ("HZD_JAX_CACHE", "JAX_DEFAULT_MATMUL_PRECISION"):
        if os.environ.get(k):
            env[k] = os.environ[k]
    if local:
        import sys

        env["PYTHONPATH"] = os.pathsep.join([os.getcwd()] + [p for p in sys.path if p])
    return {"env_vars": env}


class _SweepWorker:
    """A Ray actor: a _Runner on the devices Ray gave it, its compiled rollouts kept between calls."""

    def __init__(self, cfg, noise_seed, controller, randomize, lib, record):
        setup_jax()
        self.runner = _Runner(cfg, [], noise_seed, controller, randomize, lib[1], lib[0], record)

    def run(self, sample_list, chunks, run_dir, longest):
        import socket

        tables = {}

        def finish(c, table, traj):
            if run_dir is not None:
                _write_chunk(Path(run_dir), c, table, traj)
            else:
                tables[c.id] = table

        r = self.runner
        r.samples, r.run_seconds = sample_list, 0.0
        r.run(chunks, finish, longest=longest)
        return {"tables": tables, "compile_seconds": r.compile_seconds(), "run_seconds": r.run_seconds,
                "memory": r.memory(), "node": socket.gethostname()}


class RayPool:
    """Sweep workers on a Ray cluster: one actor per GPU (else per CPU), each running whole chunks on its
    own devices. address: a cluster ('auto', 'ray://...', host:port) or 'local' (a runtime on this
    machine); an initialized Ray (ray.init by the caller) is used as it is. Chunks go to whichever
    worker is free (two queued per worker); a worker's error stops the run (resume reruns what is missing)."""

    def __init__(self, address: str, workers: int | None = None):
        import ray

        self.ray = ray
        self.owner = not ray.is_initialized()
        if self.owner:
            local = address == "local"
            ray.init(address=None if local else address, runtime_env=ray_runtime_env(local), log_to_driver=False,
                     **({"include_dashboard": False} if local else {}))
        res = ray.cluster_resources()
        self.gpus = int(res.get("GPU", 0))
        self.opts = {"num_gpus": 1, "num_cpus": 1} if self.gpus else {"num_cpus": 1}
        self.size = workers or self.gpus or max(int(res.get("CPU", 1)), 1)
        self.actors: list = []
        self._key = None
        self.eval_actors: list = []  # the tuner's (evaluate), kept across its calls
        self._eval_key = None

    def chunk_length(self, n: int) -> int:
        """`chunk_size: auto` on the cluster: n rollouts in equal shares over the workers, at most
        DEVICE_CHUNK (GPU workers) or CPU_CHUNK each."""
        return min(DEVICE_CHUNK if self.gpus else CPU_CHUNK, -(-n // self.size))

    def run(self, cfg, sample_list, chunks, run_dir, controller, randomize, lib, progress, record, longest) -> dict:
        ray = self.ray
        out = {"tables": {}, "compile_seconds": {}, "run_seconds": 0.0, "memory": {}, "executor": "ray",
               "workers": {}}
        if not chunks:
            return out
        key = (json.dumps(resolved(cfg), sort_keys=True, default=str), id(controller), id(randomize), lib, record)
        if key != self._key:  # new actors for another sweep
            self.close_actors()
            cls = ray.remote(**self.opts)(_SweepWorker)
            self.actors = [cls.remote(cfg, seeds(cfg)["noise"], controller, randomize, lib, record)
                           for _ in range(min(self.size, len(chunks)))]
            self._key = key
        ref = ray.put(sample_list)
        longest = dict(longest or longest_chunks(chunks))
        queue, inflight = list(chunks), {}
        t0 = time.perf_counter()

        def submit(a):
            c = queue.pop(0)
            inflight[a.run.remote(ref, [c], str(run_dir) if run_dir is not None else None, longest)] = (a, c)

        for _ in range(2):
            for a in self.actors:
                if queue:
                    submit(a)
        while inflight:
            done, _ = ray.wait(list(inflight), num_returns=1)
            for h in done:
                a, c = inflight.pop(h)
                r = ray.get(h)
                out["tables"].update(r["tables"])
                for g, sec in r["compile_seconds"].items():
                    out["compile_seconds"][g] = max(out["compile_seconds"].get(g, 0.0), sec)
                out["memory"].update(r["memory"])
                out["workers"][f"{r['node']}/{self.actors.index(a)}"] = r["memory"]
                if progress is not None:
                    progress(len(c.rollouts))
                if queue:
                    submit(a)
        out["run_seconds"] = time.perf_counter() - t0 - max(out["compile_seconds"].values(), default=0.0)
        return out

    def evaluate(self, cfg, jobs: list[tuple[str, list[int]]], sample_list, noise_seed, width, controller=None) -> list[dict]:
        """eval_batch of every (scene group, rollout ids) job on the tuner's workers (created on the first
        call, kept: their compiled rollouts serve every later call); results in the jobs' order."""
        ray = self.ray
        if not self.eval_actors or self._eval_key != id(controller):
            cls = ray.remote(**self.opts)(EvalWorker)
            self.eval_actors, self._eval_key = [cls.remote(controller) for _ in range(self.size)], id(controller)
        ref = ray.put(sample_list)
        # the same group on the same actor each call (its compiled program), groups' batches spread round-robin
        hs = [self.eval_actors[i % len(self.eval_actors)].run.remote(cfg, g, rids, ref, noise_seed, width)
              for i, (g, rids) in enumerate(jobs)]
        return ray.get(hs)

    def close_actors(self) -> None:
        for a in self.actors + self.eval_actors:
            self.ray.kill(a)
        self.actors, self._key, self.eval_actors = [], None, []

    def close(self) -> None:
        self.close_actors()
        if self.owner:
            self.ray.shutdown()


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
              config_path: str | None = None, controller=None, randomize=None, ray_address: str | None = None) -> dict:
    """Run (or resume) a sweep into run_dir; returns the summary (rollouts, survival_rate, seconds, results, ...).

    controller: a ControllerSpec (hzd_jax.interface) to run instead of the config's `controller`
        section (whose kind then only selects which checks the config gets); its params' array
        fields are the `controller.*` axes. Its name is stored with the run.
    randomize: a plant randomizer of the brax form `randomize(model, keys) -> (batched_model, in_axes)`
        (hzd_jax.lab.plant.merge_randomized), applied on top of the config's plant axes.
    ray_address: run the chunks on the workers of this Ray cluster ('local': a Ray runtime on this
        machine), each on its own devices, writing into run_dir (a file system all nodes share)."""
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
    from .limits import check_commands, check_size, record_library

    check_size(cfg, config_path or "config")  # before samples() allocates a dict per rollout
    sample_list = samples(cfg)
    check_commands(cfg, sample_list, lib_path, config_path or "config")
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

    pool = RayPool(ray_address) if ray_address else None
    bar = None
    try:
        chunks = _stored_plan(run_dir, len(sample_list)) if resume else None
        if chunks is None:
            auto = auto_chunk() if pool is None else pool.chunk_length(len(sample_list))
            chunks = plan(cfg, sample_list, auto)
        atomic_write_json(cfg_file, res_cfg)
        atomic_write_json(run_dir / "manifest.json", {
            "n_rollouts": len(sample_list), "chunk_size": cfg.chunk_size,
            "chunks": [{"id": c.id, "group": c.group, "rollouts": list(c.rollouts)} for c in chunks]})
        record_library(run_dir, lib_path, lib_hash)  # a resume after a kill compares against it
        todo = [c for c in chunks if not _chunk_path(run_dir, c.id, "table").exists()]
        skipped = len(chunks) - len(todo)
        n_todo = sum(len(c.rollouts) for c in todo)
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(sample_list), initial=len(sample_list) - n_todo, unit="rollout", desc=cfg.name)
        stats = run_chunks(cfg, sample_list, todo, run_dir=run_dir, controller=controller, randomize=randomize,
                           lib=(lib_path, lib_hash), pool=pool, progress=bar.update if bar is not None else None,
                           longest=longest_chunks(chunks))
    finally:
        if pool is not None:
            pool.close()
        if bar is not None:
            bar.close()
    t_run, n_run, compile_s = stats["run_seconds"], n_todo, stats["compile_seconds"]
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
        "batch": stats["memory"], "executor": stats["executor"],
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
        "env": _env(), "compilation_cache": cache_dir, "batch": stats["memory"] or prev.get("batch", {}),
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
