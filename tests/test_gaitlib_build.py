"""The library build's orchestration: config validation, continuation order, retries, parallel
workers, resume after kill -9, Ray, and the library file's metadata.

The solver here is a cheap *test double* (`double_solver`, defined in this module and named in
the configs as "tests.test_gaitlib_build:double_solver"): it returns a GaitRecord whose arrays
are a known function of (vx, vy) and of its warm start, fails where the test scripts it to, and
logs every finished solve, so that the tests can check what the scheduler asked for. The build
refuses to write a double's gaits into gaits/ (test_double_cannot_write_shipped_library).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hzd_jax.gaitbuild import build as B
from hzd_jax.gaitbuild.config import DEFAULT_OUT, BuildConfig, GridAxis, PolishConfig, config_from_dict, load_config
from hzd_jax.gaitlib.record import COEF_SHAPES, GaitFileError, GaitRecord, load_library_arrays

DOUBLE = "tests.test_gaitlib_build:double_solver"
ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- the test double
def _coef(vx, vy, shape, salt):
    """Known arrays: affine in (vx, vy), different per field (bilinear interpolation is exact on them)."""
    k = np.arange(int(np.prod(shape)), dtype=float).reshape(shape)
    return salt + 0.5 * k + vx * (1 + 0.01 * k) - 2.0 * vy * (1 - 0.003 * k)


def double_solver(vx: float, vy: float, warm_start: GaitRecord | None = None,
                  options: dict | None = None) -> GaitRecord:
    """Test double of hzd_jax.gait.optimize.solve_gait (orchestration tests only).

    options: fail: list of [vx, vy, how] with how = "cold" (cold starts fail), "always",
    bump: list of [vx, vy, extra, [wx, wy]]: the solve at (vx, vy) returns objective + extra (a worse
    local optimum) unless warm-started from (wx, wy),
    "raise" (raises RuntimeError), or "from vx,vy" (a warm start from that neighbour fails);
    sleep: seconds per solve; log: file that gets one JSON line per finished solve;
    hold: {"after": n, "release": path, "marker_dir": dir}: once the log holds n solves, a solve writes
    marker_dir/held_<pid> and blocks until the file `release` exists (a deterministic moment to interrupt).
    """
    o = dict(options or {})
    warm = None if warm_start is None else [round(warm_start.vx, 9) + 0.0, round(warm_start.vy, 9) + 0.0]
    time.sleep(float(o.get("sleep", 0.0)))
    if "hold" in o:
        h, log = o["hold"], Path(o["log"])
        release = Path(h["release"])
        if not release.exists() and log.exists() and len(log.read_text().splitlines()) >= int(h["after"]):
            (Path(h["marker_dir"]) / f"held_{os.getpid()}").write_text(f"{vx} {vy}")
            t0 = time.monotonic()
            while not release.exists():  # waits for a condition, not for a time
                if time.monotonic() - t0 > 600:
                    raise RuntimeError("hold: never released")
                time.sleep(0.01)
    how = {(round(a, 6), round(b, 6)): h for a, b, h in o.get("fail", [])}.get((round(vx, 6), round(vy, 6)))
    if how == "raise":
        raise RuntimeError(f"scripted crash at ({vx}, {vy})")
    if how is not None and how.startswith("die once "):  # the process dies (like a crash in C), once
        marker = Path(how[len("die once "):])
        if not marker.exists():
            marker.write_text("died")
            os._exit(3)
    fail = how == "always" or (how == "cold" and warm is None) or (
        how is not None and how.startswith("from ") and warm is not None
        and np.allclose([float(x) for x in how[5:].split(",")], warm))
    n = 5
    bump = 0.0  # a worse local optimum: extra objective unless warm-started from the named neighbour
    for a, b, extra, good in o.get("bump", []):
        if np.allclose([a, b], [vx, vy]) and not (warm is not None and np.allclose(good, warm)):
            bump = float(extra)
    kw = {f: _coef(vx, vy, shp, i) for i, (f, shp) in enumerate(COEF_SHAPES.items())}
    rec = GaitRecord(vx=vx, vy=vy, x0=_coef(vx, vy, (2, 45), 9.0), t=np.tile(np.linspace(0, 0.4, n), (2, 1)),
                     qpos=np.zeros((2, n, 23)), qvel=np.zeros((2, n, 22)), qacc=np.zeros((2, n, 22)),
                     ctrl=np.zeros((2, n, 10)), wrench=np.zeros((2, n, 7)),
                     stats={"success": not fail, "status": "Infeasible_Problem_Detected" if fail else "Solve_Succeeded",
                            "iterations": 40 if warm is None else 10 + int(100 * abs(vx) + 50 * abs(vy)),
                            "objective": 1.0 + vx ** 2 + vy ** 2 + bump, "seconds": 0.01, "max_constraint_violation": 1e-9},
                     meta={"test_double": True, "warm_from": warm, "cost_weights": {"c_u": 1e-4, "c_phi": [20, 1, 30]},
                           "solver_extra": {"lam_nodes": np.zeros((2, n, 9)).tolist()}},  # read by the mirror stage
                     **kw)
    if "log" in o:
        with open(o["log"], "a") as f:
            f.write(json.dumps({"vx": vx, "vy": vy, "warm": warm, "success": not fail, "pid": os.getpid()}) + "\n")
    return rec


def _cfg(tmp_path, vx=(-0.1, 0.2, 0.1), vy=(-0.1, 0.1, 0.1), **kw) -> BuildConfig:
    opts = {"log": str(tmp_path / "solves.log"), **kw.pop("solver_options", {})}
    return BuildConfig(vx=GridAxis(*vx), vy=GridAxis(*vy), solver=DOUBLE, solver_options=opts,
                       out=tmp_path / "lib.npz", **kw)


def _log(tmp_path) -> list[dict]:
    p = tmp_path / "solves.log"
    return [json.loads(s) for s in p.read_text().splitlines()] if p.exists() else []


# ----------------------------------------------------------------------------- config
def test_config_file_round_trip_and_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("grid:\n  vx: [-0.2, 0.3, 0.1]\n  vy: [0.0, 0.0, 0.1]\nsolver: a.b:c\nout: sub/lib.npz\nworkers: 2\n")
    c = load_config(p)
    np.testing.assert_allclose(c.vx_axis, [-0.2, -0.1, 0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(c.vy_axis, [0.0])
    assert c.out == (tmp_path / "sub" / "lib.npz").resolve() and c.resolved_build_dir == Path(str(c.out) + ".build")
    assert (c.workers, c.max_attempts, c.solver) == (2, 3, "a.b:c")
    d = BuildConfig()
    assert (len(d.vx_axis), len(d.vy_axis)) == (19, 9) and d.out == DEFAULT_OUT
    assert d.vx_axis[0] == -0.6 and d.vx_axis[-1] == 1.2 and d.vy_axis[0] == -0.4 and d.vy_axis[-1] == 0.4
    assert (c.mirror, c.polish) == (False, None)
    shipped = load_config(ROOT / "configs" / "gait_library.yaml")
    assert shipped.out == DEFAULT_OUT and shipped.solver == "hzd_jax.gait.optimize:solve_gait"
    assert (len(shipped.vx_axis), len(shipped.vy_axis)) == (19, 9)
    # one config builds the whole library: half solve, mirror, fill, polish
    assert shipped.mirror and shipped.polish == PolishConfig(tol=0.02, max_rounds=4, tries=2)
    p.write_text("mirror: true\npolish: {tries: 3}\n")
    assert load_config(p).polish == PolishConfig(tries=3) and load_config(p).mirror


def test_project_solver_is_imported_directly():
    """The project's optimizer is the real function, not a name resolved by string; other names are
    the injection point of test doubles."""
    from hzd_jax.gait.optimize import solve_gait

    assert B.resolve_solver(B.DEFAULT_SOLVER) is solve_gait
    assert B.resolve_solver(DOUBLE) is double_solver
    with pytest.raises(ValueError, match="cannot be imported"):
        B.resolve_solver("tests.test_gaitlib_build:no_such_solver")


@pytest.mark.parametrize("text, key", [
    ("grid:\n  vx: [0.0, 0.25, 0.1]\n", "grid.vx"),
    ("grid:\n  vy: [0.4, -0.4, 0.1]\n", "grid.vy"),
    ("grid:\n  vz: [0, 1, 0.1]\n", "grid"),
    ("workers: -1\n", "workers"),
    ("workers: two\n", "workers"),
    ("max_attempts: 0\n", "max_attempts"),
    ("solver: not_a_path\n", "solver"),
    ("out: lib.zip\n", "out"),
    ("mirror: 1\n", "mirror"),
    ("polish: {tol: -0.1}\n", "polish.tol"),
    ("polish: {tries: 0}\n", "polish.tries"),
    ("polish: {rounds: 2}\n", "polish"),
    ("speed: 1\n", "speed"),
])
def test_config_errors_name_file_and_key(tmp_path, text, key):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ValueError) as e:
        load_config(p)
    assert str(p) in str(e.value) and repr(key)[1:-1] in str(e.value)


# ----------------------------------------------------------------------------- scheduling (pure)
def test_frontier_spreads_from_origin_with_nearest_neighbour_warm_starts():
    fr = B.Frontier(np.round(np.arange(-2, 4) * 0.1, 9), np.round(np.arange(-1, 2) * 0.1, 9), max_attempts=3)
    first = fr.ready()
    assert first == [(fr.index(0.0, 0.0), B.COLD)]  # one seed: the origin, cold
    order = []
    while True:
        r = fr.ready()
        if not r:
            break
        ij, src = r[0]
        if src is not B.COLD:
            assert src in fr.neighbours(ij) and src in fr.solved
            # the warm start is the solved neighbour nearest to (0, 0)
            assert src == min((n for n in fr.neighbours(ij) if n in fr.solved), key=fr.priority)
        order.append(ij)
        fr.record(ij, {"success": True, "warm_from": None if src is B.COLD else list(fr.speed(src))})
    assert len(order) == 18 and len(set(order)) == 18
    d = [np.hypot(*fr.speed(ij)) for ij in order]
    assert d == sorted(d)  # one worker: strictly spreading out from (0, 0)


def _simulated_sources(fr, workers, seed, fail=()):
    """Run the scheduler with `workers` in flight, finishing a random one each time; the warm-start source
    of every attempt, by gait."""
    rng = np.random.default_rng(seed)
    flight, sources = [], {}
    while True:
        for ij, src in fr.ready(busy=[f[0] for f in flight])[: workers - len(flight)]:
            flight.append((ij, src))
        if not flight:
            return sources
        ij, src = flight.pop(int(rng.integers(len(flight))))
        sources.setdefault(ij, []).append(src)
        fr.record(ij, {"success": ij not in fail or len(sources[ij]) > 1,
                       "warm_from": None if src is B.COLD else list(fr.speed(src))})


def test_frontier_warm_starts_do_not_depend_on_workers_or_finishing_order():
    axes = np.round(np.arange(-3, 6) * 0.1, 9), np.round(np.arange(-2, 3) * 0.1, 9)
    one = _simulated_sources(B.Frontier(*axes), 1, 0)
    assert len(one) == 45 and sum(s == [B.COLD] for s in one.values()) == 1
    for workers, seed in ((2, 1), (2, 2), (4, 3), (8, 4)):
        assert _simulated_sources(B.Frontier(*axes), workers, seed) == one
    # every first attempt starts from the gait's parent (its neighbour nearest to (0, 0))
    fr = B.Frontier(*axes)
    assert all(s[0] == fr.parent(ij) for ij, s in one.items() if s[0] is not B.COLD)
    # a failed gait's children wait for it to be retried, then start from their parent
    bad = fr.index(0.1, 0.0)
    many = _simulated_sources(B.Frontier(*axes), 4, 5, fail={bad})
    assert len(many[bad]) == 2 and many[fr.index(0.2, 0.0)] == [bad]


def test_frontier_retries_other_neighbour_then_cold_then_gives_up():
    fr = B.Frontier(np.array([0.0, 0.1, 0.2]), np.array([-0.1, 0.0]), max_attempts=3)
    o, a = fr.index(0.0, 0.0), fr.index(0.1, -0.1)
    for ij in (o, fr.index(0.0, -0.1), fr.index(0.1, 0.0)):
        fr.record(ij, {"success": True, "warm_from": None})
    # a = (0.1, -0.1) has solved neighbours (0, -0.1) and (0.1, 0), both 0.1 m/s from the origin
    # (ties: smaller |vx| first)
    assert fr.next_option(a) == fr.index(0.0, -0.1)
    fr.record(a, {"success": False, "warm_from": [0.0, -0.1]})
    assert fr.next_option(a) == fr.index(0.1, 0.0)
    fr.record(a, {"success": False, "warm_from": [0.1, 0.0]})
    assert fr.next_option(a) is B.COLD
    fr.record(a, {"success": False, "warm_from": None})
    assert fr.next_option(a) is False and fr.exhausted(a) and a in fr.failed


# ----------------------------------------------------------------------------- builds with the double
def _check_continuation(cfg, log):
    """Every solve except the first was warm-started from a 4-neighbour solved before it."""
    fr = B.Frontier(cfg.vx_axis, cfg.vy_axis)
    done = set()
    for i, e in enumerate(log):
        ij = fr.index(e["vx"], e["vy"])
        if e["warm"] is None:
            assert i == 0 or e["vx"] ** 2 + e["vy"] ** 2 > 0, e
        else:
            src = fr.index(*e["warm"])
            assert src in fr.neighbours(ij) and src in done, e
        if e["success"]:
            done.add(ij)


def test_inline_build_solves_grid_once_with_continuation(tmp_path):
    cfg = _cfg(tmp_path, workers=0)
    s = B.build(cfg)
    log = _log(tmp_path)
    assert s["count"] == 12 and s["solved"] == 12 and s["failed"] == [] and s["executor"] == "inline"
    assert len(log) == 12 and log[0]["warm"] is None and (log[0]["vx"], log[0]["vy"]) == (0.0, 0.0)
    assert sum(e["warm"] is None for e in log) == 1
    _check_continuation(cfg, log)
    # library contents are the solver's arrays on the grid; metadata complete
    arrays, meta = load_library_arrays(cfg.out)
    for i, vx in enumerate(cfg.vx_axis):
        for j, vy in enumerate(cfg.vy_axis):
            np.testing.assert_array_equal(arrays["alpha"][i, j], _coef(vx, vy, (2, 9, 7), 0))
            np.testing.assert_array_equal(arrays["lam"][i, j], _coef(vx, vy, (2, 7, 7), 5))
    from hzd_jax.model.assets import file_hash

    assert meta["model_hash"] == file_hash() and meta["degree"] == 6 and meta["step_time"] == 0.4
    assert meta["cost_weights"] == {"c_u": 1e-4, "c_phi": [20, 1, 30]} and meta["solver"] == DOUBLE
    assert meta["code_version"]["git_commit"] and meta["vx_axis"] == cfg.vx_axis.tolist()
    it = np.array([e["warm"] is None and 40 or 10 + int(100 * abs(e["vx"]) + 50 * abs(e["vy"])) for e in log])
    assert s["iterations"]["max"] == it.max() and s["iterations"]["median"] == np.median(it)
    # a second run finds everything solved: nothing is solved again
    s2 = B.build(cfg)
    assert s2["solved_this_run"] == 0 and s2["attempts_this_run"] == 0 and len(_log(tmp_path)) == 12


def test_resume_repairs_status_lost_after_gait_file(tmp_path):
    """A kill between writing a gait file and its status: the resume keeps the gait, repairs the status."""
    cfg = _cfg(tmp_path, vx=(0.0, 0.1, 0.1), vy=(0.0, 0.0, 0.1), workers=0)
    B.build(cfg)
    sp = B.status_path(cfg.resolved_build_dir, 0.1, 0.0)
    st = json.loads(sp.read_text())
    assert st["attempts"][-1]["warm_from"] == [0.0, 0.0]
    sp.unlink()
    s = B.build(cfg)
    assert s["solved"] == 2 and s["attempts_this_run"] == 0 and len(_log(tmp_path)) == 2
    st = json.loads(sp.read_text())
    assert st["solved"] and st["attempts"] == [dict(st["attempts"][0], recovered=True)]
    assert st["attempts"][0]["warm_from"] == [0.0, 0.0] and st["attempts"][0]["iterations"] == 20


def test_progress_report_of_a_build_dir(tmp_path):
    import fcntl

    fail = [[0.2, 0.1, "always"]]
    cfg = _cfg(tmp_path, workers=0, solver_options={"fail": fail})
    B.build(cfg)
    B.gait_path(cfg.resolved_build_dir, 0.1, 0.1).unlink()  # as if (0.1, 0.1) were being solved now
    lock = cfg.resolved_build_dir / "locks" / f"{B.gait_stem(0.1, 0.1)}.lock"
    with open(lock, "a") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        r = B.progress_report(cfg)
    assert r["count"] == 12 and r["solved"] == 10 and r["failed"] == [[0.2, 0.1]] and r["in_flight"] == [[0.1, 0.1]]
    assert r["iterations"]["n"] == 10 and r["attempts"] == 14
    assert B.progress_report(cfg)["in_flight"] == []


def test_failures_are_retried_and_recorded(tmp_path):
    fail = [[0.1, -0.1, "from 0.0,-0.1"], [0.2, 0.1, "always"], [0.0, 0.0, "cold"], [-0.1, 0.1, "raise"]]
    cfg = _cfg(tmp_path, workers=0, solver_options={"fail": fail})
    s = B.build(cfg)
    # the origin fails cold, so the next-nearest gait seeds the build; the origin is then warm-started
    log = _log(tmp_path)
    assert log[0]["warm"] is None and (log[0]["vx"], log[0]["vy"]) == (0.0, 0.0) and not log[0]["success"]
    assert log[1]["warm"] is None and log[1]["success"]
    st = json.loads(B.status_path(cfg.resolved_build_dir, 0.0, 0.0).read_text())
    assert [a["success"] for a in st["attempts"]] == [False, True] and st["attempts"][1]["warm_from"] is not None
    # (0.1, -0.1): the warm start from (0, -0.1) fails, the one from (0.1, 0) succeeds
    st = json.loads(B.status_path(cfg.resolved_build_dir, 0.1, -0.1).read_text())
    assert [(a["warm_from"], a["success"]) for a in st["attempts"]] == [([0.0, -0.1], False), ([0.1, 0.0], True)]
    # (0.2, 0.1) always fails: both neighbours, then cold, then recorded as failed
    st = json.loads(B.status_path(cfg.resolved_build_dir, 0.2, 0.1).read_text())
    assert len(st["attempts"]) == 3 and st["attempts"][-1]["warm_from"] is None and not st["solved"]
    assert all(a["status"] == "Infeasible_Problem_Detected" for a in st["attempts"])
    assert GaitRecord.load(st["attempts"][2]["record"]).stats["success"] is False  # kept for diagnosis
    # a solver exception is an attempt's error, not a crash of the build
    st = json.loads(B.status_path(cfg.resolved_build_dir, -0.1, 0.1).read_text())
    assert len(st["attempts"]) == 3 and "RuntimeError: scripted crash" in st["attempts"][0]["error"]
    assert s["solved"] == 10 and sorted(s["failed"]) == [[-0.1, 0.1], [0.2, 0.1]]
    arrays, meta = load_library_arrays(cfg.out)
    i, j = 3, 2
    assert not arrays["solved"][i, j] and np.isnan(arrays["alpha"][i, j]).all()
    assert sorted(s["retried"]) == [[-0.1, 0.1], [0.0, 0.0], [0.1, -0.1], [0.2, 0.1]]
    from hzd_jax.gaitlib.library import load_library

    with pytest.raises(GaitFileError, match="not solved"):
        load_library(cfg.out)


def test_process_pool_build_two_workers(tmp_path):
    cfg = _cfg(tmp_path, workers=2, solver_options={"sleep": 0.3})
    s = B.build(cfg)
    log = _log(tmp_path)
    assert s["solved"] == 12 and s["executor"] == "processes" and s["workers"] == 2
    assert len(log) == 12 and len({(e["vx"], e["vy"]) for e in log}) == 12
    assert len({e["pid"] for e in log}) == 2 and os.getpid() not in {e["pid"] for e in log}
    _check_continuation(cfg, log)


def test_worker_crash_is_a_failed_attempt_and_the_build_goes_on(tmp_path):
    fail = [[0.1, 0.0, f"die once {tmp_path / 'died'}"]]
    cfg = _cfg(tmp_path, workers=2, solver_options={"fail": fail, "sleep": 0.1})
    s = B.build(cfg)
    assert (tmp_path / "died").exists() and s["solved"] == 12
    st = json.loads(B.status_path(cfg.resolved_build_dir, 0.1, 0.0).read_text())
    assert "worker pool broke" in st["attempts"][0]["error"] and st["attempts"][-1]["success"]
    ok = [(e["vx"], e["vy"]) for e in _log(tmp_path) if e["success"]]
    assert len(ok) == 12 and len(set(ok)) == 12


def test_double_cannot_write_shipped_library(tmp_path):
    cfg = _cfg(tmp_path, workers=0).replace(out=DEFAULT_OUT.parent / "double.npz")
    with pytest.raises(ValueError, match="only the project's optimizer"):
        B.build(cfg)
    assert not (DEFAULT_OUT.parent / "double.npz").exists()


def test_build_dir_of_other_solver_options_is_refused(tmp_path):
    cfg = _cfg(tmp_path, vx=(0.0, 0.0, 0.1), vy=(0.0, 0.0, 0.1), workers=0)
    B.build(cfg)
    with pytest.raises(ValueError, match="solver_options"):
        B.build(cfg.replace(solver_options={"sleep": 0.0}))


_BUILD_SCRIPT = """
import sys, json
from pathlib import Path
from hzd_jax.gaitbuild.build import build
from hzd_jax.gaitbuild.config import BuildConfig, GridAxis
cfg = BuildConfig(vx=GridAxis(-0.1, 0.2, 0.1), vy=GridAxis(-0.1, 0.1, 0.1), solver={solver!r},
                  solver_options={opts!r}, out=Path({out!r}), workers=2)
s = build(cfg, progress=lambda m: print(m, flush=True))
print(json.dumps({{"solved": s["solved"], "this_run": s["solved_this_run"], "before": s["solved_before"]}}))
"""


def _children(pid: int) -> set[int]:
    """Process ids of pid's children (Linux /proc)."""
    out = set()
    for t in Path(f"/proc/{pid}/task").glob("*"):
        with contextlib.suppress(OSError):
            out |= {int(c) for c in (t / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    """pid exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _default_sigint():
    """In the child: Ctrl-C's default (a shell's background job, e.g. under nohup, inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill-9", "ctrl-c"])
def test_resume_after_kill(tmp_path, sig):
    """Really kill -9 (or Ctrl-C) a running build (2 worker processes) mid-way, then resume it.

    The moment is deterministic: after 4 solves every solve blocks (the double's `hold`) until the
    test releases it; the signal is sent once both workers are held, so no gait is half-finished
    (solved but its file not yet written) and none can finish after the signal."""
    markers = tmp_path / "held"
    markers.mkdir()
    release = tmp_path / "release"
    opts = {"log": str(tmp_path / "solves.log"),
            "hold": {"after": 4, "release": str(release), "marker_dir": str(markers)}}
    script = _BUILD_SCRIPT.format(solver=DOUBLE, opts=opts, out=str(tmp_path / "lib.npz"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    bd = tmp_path / "lib.npz.build"
    p = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True, preexec_fn=_default_sigint)
    try:
        t0 = time.monotonic()
        while len(list(markers.iterdir())) < 2:
            assert p.poll() is None, "the build ended before it was interrupted"
            assert time.monotonic() - t0 < 300, "the build never reached its hold"
            time.sleep(0.02)
        workers = _children(p.pid)
        assert workers, "no worker processes"
        p.send_signal(sig)
        assert p.wait(60) != 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    n_killed = len(list(bd.glob("gait_*.npz")))
    assert 4 <= n_killed < 12 and n_killed == len(_log(tmp_path))
    t0 = time.monotonic()
    while any(_alive(w) for w in workers):  # PR_SET_PDEATHSIG (kill -9) or the build's close (Ctrl-C)
        assert time.monotonic() - t0 < 60, f"workers outlived their killed parent: {workers}"
        time.sleep(0.02)
    assert len(list(bd.glob("gait_*.npz"))) == n_killed
    release.write_text("go")
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["solved"] == 12 and s["before"] == n_killed and s["this_run"] == 12 - n_killed
    log = _log(tmp_path)
    ok = [(e["vx"], e["vy"]) for e in log if e["success"]]
    assert len(ok) == 12 and len(set(ok)) == 12  # no gait solved twice, none lost
    # every gait's status has exactly one success
    for g in bd.glob("gait_*.json"):
        assert sum(a["success"] for a in json.loads(g.read_text())["attempts"]) == 1


def test_ray_local_runtime(tmp_path):
    pytest.importorskip("ray")
    cfg = _cfg(tmp_path, vx=(0.0, 0.2, 0.1), vy=(-0.1, 0.0, 0.1), workers=2)
    s = B.build(cfg, use_ray=True)
    log = _log(tmp_path)
    assert s["executor"] == "ray" and s["solved"] == 6 and len(log) == 6
    assert os.getpid() not in {e["pid"] for e in log}
    _check_continuation(cfg, log)


# ----------------------------------------------------------------------------- polish (re-solving after the build)
def test_find_outliers_analytic():
    from hzd_jax.gaitbuild.polish import find_outliers

    obj = {(i, j): 1.0 + 0.1 * i ** 2 + 0.2 * j ** 2 for i in range(4) for j in range(3)}  # convex: none
    cls = {k: True for k in obj}
    assert find_outliers(obj, cls, 0.01) == []
    obj[(1, 1)] += 0.3  # f = 1.6; the x pair (0,1),(2,1) predicts 1.4, the y pair 1.5
    (ij, pred, ex), = find_outliers(obj, cls, 0.01)
    assert ij == (1, 1) and abs(pred - 1.4) < 1e-12 and abs(ex - (1.6 - 1.4) / 1.4) < 1e-12
    cls[(0, 1)] = cls[(2, 1)] = False  # the x pair is of another problem class: only the y pair predicts
    (ij, pred, ex), = find_outliers(obj, cls, 0.01)
    assert ij == (1, 1) and abs(pred - 1.5) < 1e-12
    assert find_outliers(obj, cls, 0.1) == []  # excess 6.7 % < 10 %


def test_polish_replaces_a_worse_local_optimum_and_is_idempotent(tmp_path):
    from hzd_jax.gaitbuild.polish import polish

    # (0.1, 0) is warm-started from (0, 0) by continuation and lands 0.5 above its optimum,
    # which only a warm start from (0.2, 0) finds
    cfg = _cfg(tmp_path, workers=0, solver_options={"bump": [[0.1, 0.0, 0.5, [0.2, 0.0]]]})
    B.build(cfg)
    gp = B.gait_path(cfg.resolved_build_dir, 0.1, 0.0)
    assert abs(GaitRecord.load(gp).stats["objective"] - 1.51) < 1e-9
    s = polish(cfg)
    p = s["polish"]
    assert [(r["vx"], r["vy"]) for r in p["replaced"]] == [(0.1, 0.0)] and p["outliers_left"] == []
    assert abs(p["replaced"][0]["objective_after"] - 1.01) < 1e-9 and p["replaced"][0]["warm_from"] == [0.2, 0.0]
    assert abs(GaitRecord.load(gp).stats["objective"] - 1.01) < 1e-9
    atts = [a for a in B.read_status(B.status_path(cfg.resolved_build_dir, 0.1, 0.0))["attempts"] if a.get("polish")]
    # same-class neighbours, lowest objective first: (0, 0) (bumped again), then (0.2, 0) (the optimum)
    assert [a["warm_from"] for a in atts] == [[0.0, 0.0], [0.2, 0.0]]
    assert [a["replaced"] for a in atts] == [False, True]
    arrays, meta = load_library_arrays(cfg.out)
    i, j = list(np.round(arrays["vx_axis"], 6)).index(0.1), list(np.round(arrays["vy_axis"], 6)).index(0.0)
    assert abs(arrays["stat_objective"][i, j] - 1.01) < 1e-9
    again = polish(cfg)["polish"]  # nothing left to do: no solve
    assert again["attempts"] == 0 and again["replaced"] == []


def test_shipped_library_has_no_objective_outliers():
    """The shipped library is polished: no gait's objective exceeds its neighbours' prediction by 2 %
    (before `hzd gaits polish`, four vy = +-0.1 gaits did by 3-15 %)."""
    from hzd_jax.gaitbuild.polish import find_outliers

    if not DEFAULT_OUT.exists():
        pytest.skip("no shipped library")
    arrays, _ = load_library_arrays(DEFAULT_OUT)
    f, vy = arrays["stat_objective"], arrays["vy_axis"]
    obj = {(i, j): float(f[i, j]) for i in range(f.shape[0]) for j in range(f.shape[1])}
    cls = {(i, j): bool(vy[j] == 0.0) for (i, j) in obj}
    assert find_outliers(obj, cls, 0.02) == []


# ----------------------------------------------------------------------------- one command: mirror and polish stages
#: (0.1, 0.1) lands 0.5 above its optimum when warm-started from (0, 0.1) (continuation's choice); only a
#: warm start from (0.2, 0.1) finds the optimum: the polish stage must replace it and rewrite its mirror.
_BUMP = [[0.1, 0.1, 0.5, [0.2, 0.1]]]


def _library(path) -> tuple[dict, dict]:
    arrays, meta = load_library_arrays(path)
    return {k: v for k, v in arrays.items() if not k.startswith("stat_seconds")}, meta


def _assert_same_library(a, b):
    (xa, _), (xb, _) = _library(a), _library(b)
    assert sorted(xa) == sorted(xb)
    for k in xa:
        np.testing.assert_array_equal(xa[k], xb[k], err_msg=k)


def test_mirror_build_solves_half_mirrors_and_fills(tmp_path):
    from hzd_jax.gaitlib.symmetry import mirror_record

    fail = [[0.2, 0.1, "always"]]  # no source for (0.2, -0.1): the fill stage solves it
    cfg = _cfg(tmp_path, workers=0, mirror=True, solver_options={"fail": fail})
    s = B.build(cfg, command="hzd gaits build test.yaml")
    log = _log(tmp_path)
    assert s["count"] == 12 and s["solved"] == 11 and s["failed"] == [[0.2, 0.1]]
    half = [e for e in log if e["vy"] >= 0]
    assert len(half) == 8 + 2 and log[:len(half)] == half  # 7 solved + 3 failed attempts of (0.2, 0.1), first
    assert [(e["vx"], e["vy"]) for e in log if e["vy"] < 0] == [(0.2, -0.1)]  # the only optimizer solve at vy < 0
    assert log[-1]["warm"] in ([0.1, -0.1], [0.2, 0.0]) and log[-1]["success"]
    assert s["mirrored_this_run"] == 3 and s["stages"]["mirror"]["written"] == 3
    bd = cfg.resolved_build_dir
    for vx in (-0.1, 0.0, 0.1):
        src, m = GaitRecord.load(B.gait_path(bd, vx, 0.1)), GaitRecord.load(B.gait_path(bd, vx, -0.1))
        assert m.stats["mirrored_from"] == [vx, 0.1] and np.isfinite(m.stats["dynamics_residual_mujoco"])
        for k in COEF_SHAPES:
            np.testing.assert_array_equal(getattr(m, k), getattr(mirror_record(src), k))
        (att,) = B.read_status(B.status_path(bd, vx, -0.1))["attempts"]
        assert att["worker"] == "mirror" and att["mirrored_from"] == [vx, 0.1] and att["success"]
    # the library file records the command, the code version and the wall time of the run
    _, meta = load_library_arrays(cfg.out)
    run = meta["build"]["run"]
    assert run["command"] == "hzd gaits build test.yaml" and run["wall_seconds"] > 0
    assert set(run["stages"]) == {"solve_half", "mirror", "solve"}
    assert meta["build"]["runs"] == 1 and meta["build"]["wall_seconds_all_runs"] == run["wall_seconds"]
    cv = meta["code_version"]
    describe = subprocess.run(["git", "describe", "--always", "--dirty", "--tags"], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip()
    assert cv["git_describe"] == describe and len(cv["source_sha256"]) == 64
    assert cv == B.code_version()
    # a second run finds every stage done: no solve, no mirror written; the library counts both runs
    s2 = B.build(cfg)
    assert (s2["attempts_this_run"], s2["mirrored_this_run"], len(_log(tmp_path))) == (0, 0, len(log))
    assert load_library_arrays(cfg.out)[1]["build"]["runs"] == 2


def test_one_command_equals_the_four_command_chain(tmp_path):
    """`build` with mirror and polish gives the library of the old chain: build the vy >= 0 half,
    mirror the build directory, build the full grid, polish."""
    one = _cfg(tmp_path / "one", workers=0, mirror=True, polish=PolishConfig(),
               solver_options={"bump": _BUMP})
    (tmp_path / "one").mkdir()
    s = B.build(one)
    assert [(r["vx"], r["vy"]) for r in s["polish"]["replaced"]] == [(0.1, 0.1)]
    assert s["polish"]["replaced"][0]["mirror_rewritten"] and s["polish"]["outliers_left"] == []
    m = GaitRecord.load(B.gait_path(one.resolved_build_dir, 0.1, -0.1))
    assert abs(m.stats["objective"] - 1.02) < 1e-9 and m.stats["mirrored_from"] == [0.1, 0.1]

    from hzd_jax.gaitbuild.mirror import mirror_build_dir
    from hzd_jax.gaitbuild.polish import polish

    (tmp_path / "chain").mkdir()
    full = _cfg(tmp_path / "chain", workers=0, solver_options={"bump": _BUMP})
    B.build(full.replace(vy=GridAxis(0.0, 0.1, 0.1)))  # writes another library file, same build directory
    assert len(mirror_build_dir(full.resolved_build_dir)) == 4  # the four vy = 0.1 gaits onto vy = -0.1
    B.build(full)
    polish(full)
    _assert_same_library(one.out, full.out)
    # the double's solves: 8 (vy >= 0) + 2 polish warm starts of (0.1, 0.1), in both
    assert len(_log(tmp_path / "one")) == len(_log(tmp_path / "chain")) == 10


_STAGE_SCRIPT = """
import os, signal, sys
from pathlib import Path
from hzd_jax.gaitbuild.build import build
from hzd_jax.gaitbuild.config import BuildConfig, GridAxis, PolishConfig
kill_at = sys.argv[1] if len(sys.argv) > 1 else None

def progress(m):
    print(m, flush=True)
    if kill_at is not None and m.startswith(kill_at):
        os.kill(os.getpid(), signal.SIGKILL)

cfg = BuildConfig(vx=GridAxis(-0.1, 0.2, 0.1), vy=GridAxis(-0.1, 0.1, 0.1), solver={solver!r},
                  solver_options={opts!r}, mirror=True, polish=PolishConfig(), out=Path({out!r}), workers=0)
s = build(cfg, progress=progress)
print("SOLVED", s["solved"])
"""


@pytest.mark.parametrize("kill_at", ["mirror (", "  (+0.10, +0.10) warm from", "  (+0.10, +0.10) replaced"],
                         ids=["in-mirror", "in-polish", "after-replace-before-mirror-rewrite"])
def test_resume_after_kill_in_mirror_and_polish_stages(tmp_path, kill_at):
    """kill -9 the one-command build at a given point of the mirror or polish stage (the progress line
    printed right after that point), resume it: the library equals an uninterrupted build's, and no gait
    is solved twice."""
    ref = _cfg(tmp_path / "ref", workers=0, mirror=True, polish=PolishConfig(), solver_options={"bump": _BUMP})
    (tmp_path / "ref").mkdir()
    B.build(ref)
    opts = {"log": str(tmp_path / "solves.log"), "bump": _BUMP}
    script = _STAGE_SCRIPT.format(solver=DOUBLE, opts=opts, out=str(tmp_path / "lib.npz"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", script, kill_at], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == -signal.SIGKILL, r.stdout + r.stderr
    assert not (tmp_path / "lib.npz").exists()
    r = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and "SOLVED 12" in r.stdout, r.stdout + r.stderr
    _assert_same_library(ref.out, tmp_path / "lib.npz")
    log = [(e["vx"], e["vy"], None if e["warm"] is None else tuple(e["warm"])) for e in _log(tmp_path)]
    assert sorted(log) == sorted((e["vx"], e["vy"], None if e["warm"] is None else tuple(e["warm"]))
                                 for e in _log(tmp_path / "ref"))  # the same solves, none twice
    bd = tmp_path / "lib.npz.build"
    for g in bd.glob("gait_*.json"):  # one continuation success per gait (polish attempts are extra)
        atts = json.loads(g.read_text())["attempts"]
        assert sum(a["success"] and not a.get("polish") and not a.get("replaced") for a in atts) == 1, g
