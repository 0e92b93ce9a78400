"""Building the gait library: continuation over the (vx, vy) grid, in parallel, resumable.

    hzd gaits build CONFIG      (`build`: every stage below, resumable; one command, one library file)

Stages of a build (each one resumes from the build directory):
    1. solve    continuation over the vy >= 0 half of the grid (config `mirror: true`), else the whole grid
    2. mirror   (`mirror: true`) the mirror image of every solved vy > 0 gait at -vy (hzd_jax.gaitbuild.mirror)
    3. fill     continuation over the whole grid: solves what is still unsolved (mirror sources that failed)
    4. polish   (config `polish:`) re-solve gaits left on a worse local optimum (hzd_jax.gaitbuild.polish)
    5. assemble one library file, recording the command, code version and wall time of the run

Layout of a build (the build directory, default `<out>.build/`):

    build.json                       solver, solver options and model hash the build was started with
    gait_vx+0.30_vy-0.10.npz         a solved gait (GaitRecord.save, atomic); present <=> solved
    gait_vx+0.30_vy-0.10.json        the gait's status: every attempt (warm start, solver account, error)
    failed/gait_..._attempt1.npz     the record a failed attempt returned (for diagnosis; never read back)
    locks/gait_...lock               flock held by the process solving the gait

Continuation: the scheduler (`Frontier`) keeps a frontier. The grid point nearest to (0, 0)
cold-starts; every other gait has a parent, its 4-neighbour nearest to (0, 0), and its first attempt
waits for the parent and is warm-started from it, so the warm starts (and, IPOPT being deterministic
on one machine, the library) do not depend on the number of workers. A gait whose parent failed, or whose
attempt failed, is retried from another solved neighbour (nearest to (0, 0) first), then from a cold
start, up to `max_attempts` attempts; every attempt is recorded in its status file. With W workers,
W gaits are kept in flight (the ready gaits nearest to (0, 0)).

Each attempt is an idempotent task (`run_task`): it takes the gait's lock, returns at once if
the gait file already exists, else resolves the config's solver (`resolve_solver`: the project's
optimizer hzd_jax.gait.optimize.solve_gait, or a test double named "module:function"; inside the
worker: CasADi objects do not pickle, IPOPT/MUMPS is one solver per process), solves, writes the gait
file atomically and appends the attempt to the status file. Resume therefore only scans the
build directory: a build stopped at any moment (Ctrl-C, kill -9) loses no solved gait and
solves none twice (workers die with their parent: PR_SET_PDEATHSIG; a stray one still holds
the gait's lock, and the resumed task finds its gait file when it gets the lock).

Executors: `workers == 0` solves in this process (serial), else a pool of `workers` spawned
processes (threads per solver pinned to 1), or Ray (`ray_address`, or `use_ray=True` for a
local runtime) whose tasks return the path of the status file they wrote (the build directory
must then be on a file system shared by all nodes).

The final assembly writes one library file with `record.save_library`.
"""

from __future__ import annotations

import concurrent.futures as cf
from concurrent.futures.process import BrokenProcessPool
import contextlib
import dataclasses
import datetime
import importlib
import json
import math
import os
import socket
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..gaitlib.record import FORMAT_VERSION, GaitFileError, GaitRecord, save_library
from .config import DEFAULT_OUT, DEFAULT_SOLVER, BuildConfig

#: Environment of every solver process: one thread per solver.
PIN_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}

COLD = None  # warm-start source of a cold start


# ----------------------------------------------------------------------------
# names
# ----------------------------------------------------------------------------
def _clean(v: float) -> float:
    return round(float(v), 9) + 0.0  # no "-0.00"


def gait_stem(vx: float, vy: float) -> str:
    """File stem of a gait, e.g. gait_vx+0.30_vy-0.10."""
    return f"gait_vx{_clean(vx):+.2f}_vy{_clean(vy):+.2f}"


def gait_path(build_dir: Path, vx: float, vy: float) -> Path:
    return Path(build_dir) / f"{gait_stem(vx, vy)}.npz"


def status_path(build_dir: Path, vx: float, vy: float) -> Path:
    return Path(build_dir) / f"{gait_stem(vx, vy)}.json"


def resolve_solver(dotted: str) -> Callable:
    """The solver of a config: DEFAULT_SOLVER is the project's optimizer (imported here, lazily: it
    loads CasADi); any other "package.module:function" is imported by name (the injection point of
    the tests' solver double)."""
    if dotted == DEFAULT_SOLVER:
        from ..gait.optimize import solve_gait

        return solve_gait
    mod, _, fn = dotted.partition(":")
    try:
        f = getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"solver {dotted!r} cannot be imported: {e}") from e
    if not callable(f):
        raise ValueError(f"solver {dotted!r} is not callable")
    return f


def _write_json_atomic(path: Path, obj) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=True, default=float)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_status(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise GaitFileError(f"{path}: gait status file is not valid JSON: {e}") from e


# ----------------------------------------------------------------------------
# the scheduler (pure bookkeeping, no processes)
# ----------------------------------------------------------------------------
@dataclasses.dataclass
class Frontier:
    """Continuation bookkeeping over the grid (vx_axis[i], vy_axis[j]).

    solved: grid indices (i, j) with a solved gait
    attempts: (i, j) -> list of attempt dicts; an attempt's "warm_from" is [vx, vy] of the
        neighbour it was warm-started from, or None for a cold start
    """

    vx_axis: np.ndarray
    vy_axis: np.ndarray
    max_attempts: int = 3
    solved: set = dataclasses.field(default_factory=set)
    attempts: dict = dataclasses.field(default_factory=dict)

    @property
    def points(self) -> list[tuple[int, int]]:
        return [(i, j) for i in range(len(self.vx_axis)) for j in range(len(self.vy_axis))]

    def speed(self, ij) -> tuple[float, float]:
        return _clean(self.vx_axis[ij[0]]), _clean(self.vy_axis[ij[1]])

    def index(self, vx: float, vy: float) -> tuple[int, int] | None:
        i = int(np.argmin(np.abs(self.vx_axis - vx)))
        j = int(np.argmin(np.abs(self.vy_axis - vy)))
        if abs(self.vx_axis[i] - vx) > 1e-6 or abs(self.vy_axis[j] - vy) > 1e-6:
            return None
        return i, j

    def priority(self, ij) -> tuple:
        """Order of spreading: distance of the speed from (0, 0), ties broken by the speed."""
        vx, vy = self.speed(ij)
        return (round(math.hypot(vx, vy), 9), abs(vx), abs(vy), vx, vy)

    def neighbours(self, ij) -> list[tuple[int, int]]:
        i, j = ij
        n, m = len(self.vx_axis), len(self.vy_axis)
        return [(a, b) for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)) if 0 <= a < n and 0 <= b < m]

    def parent(self, ij) -> tuple[int, int] | None:
        """The neighbour a gait's first attempt starts from: its neighbour nearest to (0, 0), if nearer than
        the gait itself (None for the seed). Fixed by the grid alone, so the warm starts, and the library,
        do not depend on the number of workers or on which solve finished first."""
        p = min(self.neighbours(ij), key=self.priority, default=None)
        return p if p is not None and self.priority(p) < self.priority(ij) else None

    def _tried(self, ij) -> tuple[set, bool]:
        warm, cold = set(), False
        for a in self.attempts.get(ij, []):
            if a.get("warm_from") is None:
                cold = True
            else:
                k = self.index(*a["warm_from"])
                if k is not None:
                    warm.add(k)
        return warm, cold

    def exhausted(self, ij) -> bool:
        return len(self.attempts.get(ij, [])) >= self.max_attempts

    def next_option(self, ij):
        """The warm-start source of the gait's next attempt: a neighbour index, COLD, or False (not ready)."""
        if ij in self.solved or self.exhausted(ij):
            return False
        if not self.attempts.get(ij):
            parent = self.parent(ij)
            if parent is not None and parent not in self.solved and not self.exhausted(parent):
                return False  # first attempt: wait for the parent, whatever else is solved already
            if parent in self.solved:
                return parent
        warm, cold = self._tried(ij)
        nbs = sorted((n for n in self.neighbours(ij) if n in self.solved and n not in warm), key=self.priority)
        if nbs:
            return nbs[0]
        if self.attempts.get(ij) and not cold:
            return COLD
        return False

    def ready(self, busy=()) -> list[tuple[tuple[int, int], tuple[int, int] | None]]:
        """[(gait, warm-start source)] of the gaits that can start now, nearest to (0, 0) first.

        When nothing is ready and nothing is in flight, the unsolved gait nearest to (0, 0) that
        has not been cold-started yet is cold-started (the first gait of a build is such a seed).
        """
        busy = set(busy)
        out = []
        for ij in self.points:
            if ij in busy:
                continue
            opt = self.next_option(ij)
            if opt is not False:
                out.append((ij, opt))
        out.sort(key=lambda t: self.priority(t[0]))
        if not out and not busy:
            seeds = [ij for ij in self.points
                     if ij not in self.solved and not self.exhausted(ij) and not self._tried(ij)[1]]
            if seeds:
                out = [(min(seeds, key=self.priority), COLD)]
        return out

    def record(self, ij, attempt: dict) -> None:
        self.attempts.setdefault(ij, []).append(attempt)
        if attempt.get("success"):
            self.solved.add(ij)

    @property
    def failed(self) -> list[tuple[int, int]]:
        return [ij for ij in self.points if ij not in self.solved]


# ----------------------------------------------------------------------------
# one task (runs in the worker)
# ----------------------------------------------------------------------------
@contextlib.contextmanager
def _flock(path: Path):
    """Exclusive lock held while solving a gait (released by the OS if the holder dies)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    f = open(path, "a")
    try:
        try:
            import fcntl

            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        except (ImportError, OSError):  # no flock (e.g. some network file systems): scheduler order only
            pass
        yield
    finally:
        f.close()


def run_task(task: dict) -> str:
    """Solve one gait attempt; idempotent. Returns the path of the gait's status file.

    task: vx, vy [m/s]; build_dir; solver (dotted path); options (dict); warm_from [vx, vy] or None;
    attempt (its number, 1-based).
    """
    build_dir = Path(task["build_dir"])
    vx, vy = float(task["vx"]), float(task["vy"])
    gpath, spath = gait_path(build_dir, vx, vy), status_path(build_dir, vx, vy)
    with _flock(build_dir / "locks" / f"{gait_stem(vx, vy)}.lock"):
        if gpath.exists():  # solved already (e.g. by a worker of an interrupted run): nothing to do
            return str(spath)
        attempt = {"attempt": int(task["attempt"]), "warm_from": task["warm_from"], "success": False,
                   "worker": f"{socket.gethostname()}:{os.getpid()}",
                   "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        t0 = time.perf_counter()
        try:
            warm = None
            if task["warm_from"] is not None:
                warm = GaitRecord.load(gait_path(build_dir, *task["warm_from"]))
            solve = resolve_solver(task["solver"])
            rec = solve(vx, vy, warm_start=warm, options=dict(task["options"]))
            if not isinstance(rec, GaitRecord):
                raise TypeError(f"solver {task['solver']!r} returned {type(rec).__name__}, not a GaitRecord")
            if abs(rec.vx - vx) > 1e-9 or abs(rec.vy - vy) > 1e-9:
                raise ValueError(f"solver returned the gait of ({rec.vx}, {rec.vy}) for ({vx}, {vy})")
            st = rec.stats
            attempt.update({k: st.get(k) for k in ("status", "iterations", "objective", "seconds",
                                                   "max_constraint_violation")})
            attempt["success"] = bool(st.get("success", False))
            attempt["error"] = None
            rec.meta["build_warm_from"] = task["warm_from"]  # lets a resume repair the status file
            if attempt["success"]:
                rec.save(gpath)
            else:  # kept for diagnosis, never read by the build
                fp = build_dir / "failed" / f"{gait_stem(vx, vy)}_attempt{task['attempt']}.npz"
                attempt["record"] = str(rec.save(fp))
        except Exception as e:  # the attempt failed; the build goes on (retry from another start)
            attempt["error"] = f"{type(e).__name__}: {e}"
        attempt["wall_seconds"] = time.perf_counter() - t0
        attempt["finished"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        _append_attempt(spath, vx, vy, attempt)
    return str(spath)


def _append_attempt(spath: Path, vx: float, vy: float, attempt: dict) -> None:
    st = read_status(spath) if spath.exists() else {"vx": _clean(vx), "vy": _clean(vy), "attempts": []}
    st["attempts"].append(attempt)
    st["solved"] = bool(attempt.get("success")) or bool(st.get("solved"))
    _write_json_atomic(spath, st)


def _worker_init(parent_pid: int) -> None:
    """Solver process start: ignore Ctrl-C (the parent stops the build) and die with the parent."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


# ----------------------------------------------------------------------------
# executors: submit(task) -> handle, wait(handles) -> done handles, result(handle) -> status path
# ----------------------------------------------------------------------------
class _Inline:
    name = "inline"

    def __init__(self):
        self.slots = 1

    def submit(self, task):
        f = cf.Future()
        try:
            f.set_result(run_task(task))
        except Exception as e:  # noqa: BLE001 (recorded by the caller)
            f.set_exception(e)
        return f

    def wait(self, handles):
        return list(handles)

    def result(self, h):
        return h.result()

    def close(self, interrupted=False):
        pass


@contextlib.contextmanager
def _pinned_environment():
    old = {k: os.environ.get(k) for k in PIN_ENV}
    os.environ.update(PIN_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _Processes:
    name = "processes"

    def __init__(self, workers: int):
        import multiprocessing as mp

        self.slots = workers
        self._env = _pinned_environment()
        self._env.__enter__()  # spawned children inherit the pinned environment
        self.pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                           initializer=_worker_init, initargs=(os.getpid(),))

    def submit(self, task):
        return self.pool.submit(run_task, task)

    def wait(self, handles):
        done, _ = cf.wait(list(handles), return_when=cf.FIRST_COMPLETED)
        return list(done)

    def result(self, h):
        return h.result()

    def close(self, interrupted=False):
        if interrupted:
            for p in list(getattr(self.pool, "_processes", {}).values()):
                with contextlib.suppress(Exception):
                    p.kill()
        self.pool.shutdown(wait=not interrupted, cancel_futures=True)
        self._env.__exit__(None, None, None)


class _Ray:
    name = "ray"

    def __init__(self, workers: int, address: str | None):
        import ray

        self.ray = ray
        self.owner = not ray.is_initialized()
        env = {"env_vars": dict(PIN_ENV)}
        if self.owner:
            if address:
                ray.init(address=address, runtime_env=env, log_to_driver=False)
            else:  # a local runtime (tests, one machine); workers must find this checkout's modules
                env["env_vars"]["PYTHONPATH"] = os.pathsep.join([os.getcwd()] + [p for p in sys.path if p])
                ray.init(num_cpus=max(workers, 1), include_dashboard=False, runtime_env=env,
                         log_to_driver=False)
        self.slots = max(workers, 1) if not address else max(int(ray.cluster_resources().get("CPU", 1)), 1)
        self.remote = ray.remote(num_cpus=1, max_retries=0)(run_task)

    def submit(self, task):
        return self.remote.remote(task)

    def wait(self, handles):
        done, _ = self.ray.wait(list(handles), num_returns=1)
        return done

    def result(self, h):
        return self.ray.get(h)

    def close(self, interrupted=False):
        if self.owner:
            self.ray.shutdown()


# ----------------------------------------------------------------------------
# the build
# ----------------------------------------------------------------------------
def code_version() -> dict:
    """Package version, git commit and `git describe --always --dirty --tags` of this checkout (dirty:
    uncommitted changes under hzd_jax/ or models/), and the sha256 of the hzd_jax sources (every .py file
    under hzd_jax/, by relative path and content; identifies the code where git is not available)."""
    import hashlib
    import subprocess
    from importlib import metadata

    pkg_dir = Path(__file__).resolve().parents[1]
    root = pkg_dir.parent
    try:
        pkg = metadata.version("hzd_jax")
    except metadata.PackageNotFoundError:
        pkg = None
    commit, dirty, describe = None, None, None
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                timeout=10).stdout.strip() or None
        if commit:
            dirty = bool(subprocess.run(["git", "status", "--porcelain", "--", "hzd_jax", "models"], cwd=root,
                                        capture_output=True, text=True, timeout=10).stdout.strip())
            describe = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=root,
                                      capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        pass
    h = hashlib.sha256()
    for f in sorted(pkg_dir.rglob("*.py")):
        h.update(f.relative_to(pkg_dir).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return {"package": pkg, "git_commit": commit, "git_dirty": dirty, "git_describe": describe,
            "source_sha256": h.hexdigest()}


def _check_destination(cfg: BuildConfig) -> None:
    """Only the project's own optimizer may write into gaits/ (the shipped libraries)."""
    gaits = DEFAULT_OUT.parent.resolve()
    for p in (Path(cfg.out), cfg.resolved_build_dir):
        p = p.resolve()
        if (p == gaits or gaits in p.parents) and cfg.solver != DEFAULT_SOLVER:
            raise ValueError(f"out/build_dir {p} is inside {gaits} (the shipped gait libraries): only the "
                             f"project's optimizer {DEFAULT_SOLVER!r} may write there, not {cfg.solver!r}")


def _manifest(cfg: BuildConfig, model_hash: str) -> dict:
    return {"format_version": FORMAT_VERSION, "solver": cfg.solver, "solver_options": cfg.solver_options,
            "model_hash": model_hash}


def _open_build_dir(cfg: BuildConfig, model_hash: str) -> Path:
    bd = cfg.resolved_build_dir
    bd.mkdir(parents=True, exist_ok=True)
    mpath = bd / "build.json"
    want = json.loads(json.dumps(_manifest(cfg, model_hash), default=float))
    if mpath.exists():
        have = read_status(mpath)
        for k in want:
            if have.get(k) != want[k]:
                raise ValueError(f"{mpath}: this build directory was started with {k} = {have.get(k)!r}, but "
                                 f"the config {cfg.source or ''} asks for {want[k]!r}: use another build_dir "
                                 f"or delete {bd}")
    else:
        _write_json_atomic(mpath, want)
    for tmp in bd.glob(".*.part"):  # half-written files of a killed writer (never read)
        with contextlib.suppress(OSError):
            tmp.unlink()
    return bd


def scan(frontier: Frontier, build_dir: Path) -> int:
    """Load the state of a (possibly interrupted) build into the frontier; returns the number solved."""
    for ij in frontier.points:
        vx, vy = frontier.speed(ij)
        gp, sp = gait_path(build_dir, vx, vy), status_path(build_dir, vx, vy)
        st = read_status(sp) if sp.exists() else {"vx": vx, "vy": vy, "attempts": []}
        atts = list(st.get("attempts", []))
        if gp.exists():
            if not any(a.get("success") for a in atts):  # killed between gait file and status: repair
                rec = GaitRecord.load(gp)
                atts.append({"attempt": len(atts) + 1, "warm_from": rec.meta.get("build_warm_from"), "success": True,
                             "recovered": True, **{k: rec.stats.get(k) for k in
                                                   ("status", "iterations", "objective", "seconds")}})
                st["attempts"], st["solved"] = atts, True
                _write_json_atomic(sp, st)
            atts = [a for a in atts if not a.get("success")] + [next(a for a in atts if a.get("success"))]
        else:
            atts = [dict(a, success=False) for a in atts]
        for a in atts:
            frontier.record(ij, a)
    return len(frontier.solved)


def progress_report(cfg: BuildConfig) -> dict:
    """Read-only state of a build directory (a build may be running): solved, failed so far, in flight
    (gait lock held), attempts, and the distributions of the solved gaits' iterations/seconds/objective."""
    from ..gaitlib.summary import distribution

    bd = cfg.resolved_build_dir
    if not bd.exists():
        raise FileNotFoundError(f"build directory not found: {bd} (config {cfg.source})")
    fr = Frontier(cfg.vx_axis, cfg.vy_axis, cfg.max_attempts)
    solved, exhausted, running, ok = [], [], [], []
    n_att = 0
    for ij in fr.points:
        vx, vy = fr.speed(ij)
        sp = status_path(bd, vx, vy)
        atts = read_status(sp).get("attempts", []) if sp.exists() else []
        n_att += len(atts)
        if gait_path(bd, vx, vy).exists():
            solved.append([vx, vy])
            ok += [a for a in atts if a.get("success")][:1]
        elif len(atts) >= cfg.max_attempts:
            exhausted.append([vx, vy])
        lock = bd / "locks" / f"{gait_stem(vx, vy)}.lock"
        if lock.exists() and not gait_path(bd, vx, vy).exists() and _locked(lock):
            running.append([vx, vy])
    return {"build_dir": str(bd), "count": len(fr.points), "solved": len(solved), "failed": exhausted,
            "in_flight": running, "attempts": n_att,
            "iterations": distribution([a.get("iterations") for a in ok]),
            "seconds": distribution([a.get("seconds") for a in ok]),
            "wall_seconds": distribution([a.get("wall_seconds") for a in ok]),
            "objective": distribution([a.get("objective") for a in ok])}


def _locked(path: Path) -> bool:
    """Whether another process holds the gait's flock (it is being solved)."""
    import fcntl

    with open(path, "a") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
        return False


@contextlib.contextmanager
def build_lock(bd: Path):
    """Exclusive lock of a build directory for one build or polish at a time (released if the holder dies)."""
    import fcntl

    lockf = open(bd / ".build.lock", "a")
    try:
        fcntl.flock(lockf.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        lockf.close()
        raise ValueError(f"{bd}: another build or polish is running on this build directory") from e
    try:
        yield
    finally:
        lockf.close()


def _make_executor(workers: int, ray_address: str | None, use_ray: bool):
    if ray_address or use_ray:
        return _Ray(workers, ray_address)
    return _Inline() if workers == 0 else _Processes(workers)


def solve_frontier(fr: Frontier, cfg: BuildConfig, bd: Path, ex, workers: int, say: Callable[[str], None],
                   label: str = "") -> tuple[int, object]:
    """Run the continuation over fr's grid until no gait is ready (solved or out of attempts); returns
    (attempts run, the executor: a new one if a solver process died and broke the pool)."""
    n_total = len(fr.points)
    attempts_run = 0
    in_flight: dict = {}
    while True:
        for ij, src in fr.ready([v[0] for v in in_flight.values()])[: max(ex.slots - len(in_flight), 0)]:
            vx, vy = fr.speed(ij)
            task = {"vx": vx, "vy": vy, "build_dir": str(bd), "solver": cfg.solver,
                    "options": cfg.solver_options, "attempt": len(fr.attempts.get(ij, [])) + 1,
                    "warm_from": None if src is COLD else list(fr.speed(src))}
            in_flight[ex.submit(task)] = (ij, task)
        if not in_flight:
            return attempts_run, ex
        for h in ex.wait(list(in_flight)):
            if h not in in_flight:  # dropped with a broken pool below
                continue
            ij, task = in_flight.pop(h)
            vx, vy = fr.speed(ij)
            try:
                st = read_status(Path(ex.result(h)))
                att = st["attempts"][-1] if st.get("attempts") else {"success": False}
                if gait_path(bd, vx, vy).exists() and not att.get("success"):
                    att = next(a for a in st["attempts"] if a.get("success"))
            except BrokenProcessPool as e:  # a solver process died (e.g. a crash in C)
                lost = [(ij, task)] + list(in_flight.values())
                for k, t in lost:
                    a = {"attempt": t["attempt"], "success": False, "warm_from": t["warm_from"],
                         "error": f"worker pool broke while this gait was in flight: {e}"}
                    _append_attempt(status_path(bd, *fr.speed(k)), *fr.speed(k), a)
                    fr.record(k, a)
                attempts_run += len(lost)
                say(f"worker pool broke; {len(lost)} gait(s) in flight recorded as failed attempts")
                ex.close(interrupted=True)
                ex, in_flight = _Processes(workers), {}
                break
            except Exception as e:  # noqa: BLE001 (the task failed outside the solver)
                att = {"attempt": task["attempt"], "success": False,
                       "warm_from": task["warm_from"], "error": f"task failed: {type(e).__name__}: {e}"}
                _append_attempt(status_path(bd, vx, vy), vx, vy, att)
            attempts_run += 1
            fr.record(ij, att)
            src = "cold" if att.get("warm_from") is None else f"warm from {tuple(att['warm_from'])}"
            say(f"{label}[{len(fr.solved)}/{n_total}] ({vx:+.2f}, {vy:+.2f}) {src}: "
                f"{'solved' if att.get('success') else 'FAILED'} {att.get('status') or att.get('error')} "
                f"it={att.get('iterations')} obj={att.get('objective')} t={att.get('seconds')}")


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def build(cfg: BuildConfig, workers: int | None = None, ray_address: str | None = None, use_ray: bool = False,
          progress: Callable[[str], None] | None = None, command: str | None = None) -> dict:
    """Build (or resume) the library of `cfg`, every stage (module docstring); returns the summary
    (`summary.library_file_summary` of the written library plus this run's command, wall_seconds,
    stages, solved_before, solved_this_run, mirrored_this_run, attempts_this_run, workers, executor, and
    `polish` when the config polishes).

    workers / ray_address override the config's; use_ray=True runs a local Ray runtime; command (the
    command line that runs this build) is recorded in the library file.
    """
    from hzd_jax.model.assets import file_hash

    t_start = time.perf_counter()
    started = _now()
    workers = cfg.resolved_workers if workers is None else workers
    ray_address = ray_address or cfg.ray_address
    if workers < 0:
        raise ValueError(f"workers: expected an integer >= 0, got {workers}")
    _check_destination(cfg)
    resolve_solver(cfg.solver)  # fail fast on a wrong name (the workers resolve it again)
    model_hash = file_hash()
    bd = _open_build_dir(cfg, model_hash)
    say = progress or (lambda s: None)

    with build_lock(bd):
        fr = Frontier(cfg.vx_axis, cfg.vy_axis, cfg.max_attempts)
        n_before = scan(fr, bd)
        say(f"build {bd}: {n_before}/{len(fr.points)} gaits solved already")
        load_start = os.getloadavg()[0]  # other work on the machine slows the solves: recorded with the run
        stages: dict = {}
        attempts_run, mirrored = 0, []
        ex = _make_executor(workers, ray_address, use_ray)
        slots, ex_name = ex.slots, ex.name
        interrupted = False
        try:
            if cfg.mirror:
                t = time.perf_counter()
                half = Frontier(cfg.vx_axis, cfg.vy_axis[cfg.vy_axis >= 0], cfg.max_attempts)
                scan(half, bd)
                n, ex = solve_frontier(half, cfg, bd, ex, workers, say, "vy >= 0 ")
                attempts_run += n
                stages["solve_half"] = {"wall_seconds": time.perf_counter() - t, "attempts": n,
                                        "solved": len(half.solved), "count": len(half.points)}
                t = time.perf_counter()
                from .mirror import mirror_build_dir

                mirrored = mirror_build_dir(bd, cfg.vx_axis, cfg.vy_axis, progress=say)
                stages["mirror"] = {"wall_seconds": time.perf_counter() - t, "written": len(mirrored)}
                fr = Frontier(cfg.vx_axis, cfg.vy_axis, cfg.max_attempts)
                scan(fr, bd)
            t = time.perf_counter()
            n, ex = solve_frontier(fr, cfg, bd, ex, workers, say)
            attempts_run += n
            stages["solve"] = {"wall_seconds": time.perf_counter() - t, "attempts": n, "solved": len(fr.solved),
                               "count": len(fr.points)}
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            ex.close(interrupted=interrupted)
        polished = None
        if cfg.polish is not None:
            from .polish import polish_gaits

            t = time.perf_counter()
            polished = polish_gaits(cfg, bd, fr, cfg.polish, say)
            stages["polish"] = {"wall_seconds": time.perf_counter() - t, "attempts": polished["attempts"],
                                "replaced": len(polished["replaced"])}
        run = {"command": command, "started": started, "wall_seconds": time.perf_counter() - t_start,
               "stages": stages, "solved_before": n_before, "solved_this_run": len(fr.solved) - n_before,
               "mirrored_this_run": len(mirrored), "attempts_this_run": attempts_run, "workers": slots,
               "executor": ex_name, "host": socket.gethostname(), "cpu_count": os.cpu_count(),
               "load_average_1min": [load_start, os.getloadavg()[0]]}
        record_run(bd, run)
        summary = assemble(cfg, fr, bd, model_hash, run)
        summary.update(run)
        if polished is not None:
            summary["polish"] = polished
        return summary


def record_run(bd: Path, run: dict) -> None:
    """Append a completed run (build or polish) to the build directory's runs.jsonl (the benchmark and
    the library file's total wall time sum them)."""
    with open(bd / "runs.jsonl", "a") as f:
        f.write(json.dumps(run, default=float) + "\n")


def _runs(bd: Path) -> list[dict]:
    p = bd / "runs.jsonl"
    return [json.loads(s) for s in p.read_text().splitlines() if s.strip()] if p.exists() else []


def _small_meta(meta: dict, limit: int = 2000) -> dict:
    """The solver's record meta without its bulky entries (arrays of warm-start data)."""
    out = {}
    for k, v in meta.items():
        txt = json.dumps(v, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
        if len(txt) <= limit and k != "build_warm_from":
            out[k] = json.loads(txt)
    return out


def assemble(cfg: BuildConfig, fr: Frontier, bd: Path, model_hash: str, run: dict | None = None) -> dict:
    """Write the library file from the solved gait files; returns its summary.

    run: the run that assembles it (command, wall_seconds, stages), recorded as meta build.run next to
    build.runs (completed runs of this build directory) and build.wall_seconds_all_runs (their sum)."""
    records, gaits = {}, []
    weights = None
    for ij in fr.points:
        vx, vy = fr.speed(ij)
        gp = gait_path(bd, vx, vy)
        atts = read_status(status_path(bd, vx, vy)).get("attempts", []) if status_path(bd, vx, vy).exists() else []
        gaits.append({"vx": vx, "vy": vy, "solved": gp.exists(), "attempts": atts})
        if not gp.exists():
            continue
        rec = GaitRecord.load(gp)
        mh = rec.meta.get("model_hash")
        if mh is not None and mh != model_hash:
            raise GaitFileError(f"{gp}: gait was solved for model {mh[:12]}..., the model is {model_hash[:12]}...")
        if rec.meta.get("test_double") and DEFAULT_OUT.parent.resolve() in Path(cfg.out).resolve().parents:
            raise ValueError(f"{gp}: a test double's gait cannot go into {DEFAULT_OUT.parent}")
        w = rec.meta.get("cost_weights", rec.meta.get("cost"))
        if weights is None:
            weights = w
        elif w is not None and json.dumps(w, sort_keys=True, default=float) != json.dumps(
                weights, sort_keys=True, default=float):
            raise GaitFileError(f"{gp}: cost weights {w} differ from the other gaits' {weights}")
        records[ij] = rec
    first = next(iter(records.values()), None)
    meta = {"model_hash": model_hash, "code_version": code_version(), "cost_weights": weights,
            "solver": cfg.solver, "solver_options": cfg.solver_options,
            "solver_meta": _small_meta(first.meta) if first is not None else None,
            "build": {"config": cfg.to_dict(), "gaits": gaits, "date": _now(), "run": run,
                      "runs": len(_runs(bd)),
                      "wall_seconds_all_runs": sum(float(r.get("wall_seconds", 0.0)) for r in _runs(bd))}}
    path = save_library(cfg.out, cfg.vx_axis, cfg.vy_axis, records, meta)
    from ..gaitlib.summary import library_file_summary

    return library_file_summary(path)
