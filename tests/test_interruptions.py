"""kill -9 at random moments, then resume: `hzd sweep` and `hzd gaits build` (real processes, slow tier).

Whatever moment a kill lands on (seeded random delays: the assertions hold for any of them), the
resumed run's results equal an uninterrupted run's row for row (no rollout or gait lost or
duplicated), and a resume with another config or library is refused before it runs anything.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.test_gaitlib_build import DOUBLE, _alive, _children

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
pytestmark = pytest.mark.slow

# 24 rollouts in 6 chunks of the shapes of tests/test_lab_sweep.py (0.5 s, batch 4: the compile cache is shared)
SWEEP = """
name: kill_test
seed: 11
duration: 0.5
chunk_size: 4
record_hz: 1000
fixed: {push.time: 0.1, push.duration: 0.1}
grid: {push.force: [0, 100, 250]}
random:
  n: 8
  axes:
    plant.mass_scale: {dist: uniform, low: 0.9, high: 1.1}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
"""


def _hzd(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "hzd_jax.cli", *map(str, args)], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def _kill_after(args, delay: float, ready=lambda: True, stop=lambda: False) -> tuple[int, set[int]]:
    """Start `hzd args`; once ready() holds, kill -9 it after `delay` more seconds or as soon as stop() holds
    (unless it ended first). Returns (exit code, its child processes)."""
    p = subprocess.Popen([sys.executable, "-m", "hzd_jax.cli", *map(str, args)], cwd=ROOT, env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: set[int] = set()
    try:
        t_start = time.monotonic()
        while p.poll() is None and not ready():
            assert time.monotonic() - t_start < 600, "the run never got ready to be killed"
            kids |= _children(p.pid)
            time.sleep(0.02)
        t0 = time.monotonic()
        while time.monotonic() - t0 < delay and p.poll() is None and not stop():
            kids |= _children(p.pid)
            time.sleep(0.02)
        if p.poll() is None:
            p.kill()
        rc = p.wait(60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    t0 = time.monotonic()
    while any(_alive(k) for k in kids):  # a build's solver processes die with it (PR_SET_PDEATHSIG)
        assert time.monotonic() - t0 < 60, f"children outlived their killed parent: {kids}"
        time.sleep(0.02)
    return rc, kids


def _table(run: Path) -> dict:
    from hzd_jax.lab.sweep import read_table, table_path

    return read_table(table_path(run / "results"))


def test_sweep_survives_random_kills(tmp_path):
    cfg = tmp_path / "kill_test.yaml"
    cfg.write_text(SWEEP)
    ref = tmp_path / "ref"
    r = _hzd("sweep", cfg, "--out", ref, "--no-progress", "--json")
    assert r.returncode == 0, r.stderr
    rng = random.Random(24)
    run = tmp_path / "run"

    def n_chunks() -> int:
        return len(list((run / "chunks").glob("chunk_*"))) if (run / "chunks").exists() else 0

    # kills at random moments: during start-up / compile (a random delay, cut short once one more chunk is
    # written, so that it lands before the run can end however fast the machine), and inside the chunk loop
    # (once 1-2 more chunks are written, then a random 0-1.5 s, cut short at the fifth chunk; the first of
    # these at once, so at least one kill lands between chunks for sure)
    kills, chunks_seen = 0, []
    for i in range(6):
        if n_chunks() >= 6:
            break
        if i % 2 == 0:
            target = min(n_chunks() + rng.randint(1, 2), 5)
            rc, _ = _kill_after(["sweep", cfg, "--out", run, "--resume", "--no-progress"],
                                0.0 if i == 0 else rng.uniform(0.0, 1.5), lambda: n_chunks() >= target,
                                stop=lambda: n_chunks() >= 5)
        else:
            nxt = min(n_chunks() + 1, 5)
            rc, _ = _kill_after(["sweep", cfg, "--out", run, "--resume", "--no-progress"], rng.uniform(1.0, 20.0),
                                stop=lambda: n_chunks() >= nxt)
        kills += rc == -9
        chunks_seen.append(n_chunks())
    r = _hzd("sweep", cfg, "--out", run, "--resume", "--no-progress", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["rollouts"] == 24 and s["chunks"] == 6
    assert kills >= 3 and any(0 < c < 6 for c in chunks_seen), f"{kills} kills, chunks after each {chunks_seen}"
    print(f"sweep: {kills} kills, chunks after each: {chunks_seen}")
    a, b = _table(ref), _table(run)
    assert a.keys() == b.keys() and list(b["rollout"]) == list(range(24))  # none lost, none twice
    for k in a:
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)  # row for row, bit for bit (same chunking)
    # a resume with another config is refused, and runs nothing
    cfg2 = tmp_path / "kill_test2.yaml"
    cfg2.write_text(SWEEP.replace("seed: 11", "seed: 12"))
    before = sorted(p.name for p in (run / "chunks").iterdir())
    r = _hzd("sweep", cfg2, "--out", run, "--resume", "--no-progress")
    assert r.returncode == 2 and "['seed']" in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in (run / "chunks").iterdir()) == before


def test_sweep_resume_with_another_library_after_kill(tmp_path):
    """The library's sha256 is in run.json before the first chunk: a walking sweep killed while it
    compiles refuses a resume once its library file was rebuilt (before it would run any chunk)."""
    shipped = ROOT / "gaits" / "cassie_library.npz"
    if not shipped.exists():
        pytest.skip("no gaits/cassie_library.npz")
    lib = tmp_path / "lib.npz"
    lib.write_bytes(shipped.read_bytes())
    cfg = tmp_path / "walk.yaml"
    cfg.write_text("name: w\nduration: 0.5\nchunk_size: 2\ncontroller: {kind: walking}\n"
                   "grid: {command.vx: [0.0, 0.3]}\n")
    run = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "hzd_jax.cli", "sweep", str(cfg), "--out", str(run), "--library",
                          str(lib), "--no-progress"], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while not (run / "run.json").exists():  # written before the first chunk (and its compile)
            assert p.poll() is None and time.monotonic() - t0 < 300
            time.sleep(0.02)
        p.kill()
        p.wait(60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert not list((run / "chunks").glob("chunk_*"))
    assert json.loads((run / "run.json").read_text())["library_hash"]
    with np.load(shipped) as z:  # the library rebuilt in place: same path, other content
        arrays = {k: z[k] for k in z.files}
    arrays["meta"] = np.array(json.dumps({**json.loads(str(arrays["meta"])), "note": "rebuilt"}))
    np.savez(lib, **arrays)
    r = _hzd("sweep", cfg, "--out", run, "--resume", "--library", lib, "--no-progress")
    assert r.returncode == 2 and "library changed" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not list((run / "chunks").glob("chunk_*"))


def _build_cfg(tmp_path: Path, name: str, opts: dict) -> Path:
    p = tmp_path / f"{name}.yaml"
    p.write_text(json.dumps({"grid": {"vx": [-0.2, 0.3, 0.1], "vy": [-0.1, 0.2, 0.1]}, "solver": DOUBLE,
                             "solver_options": opts, "out": str(tmp_path / f"{name}.npz"), "workers": 2}))
    return p  # JSON is YAML


def test_gaits_build_survives_random_kills(tmp_path):
    from hzd_jax.gaitlib.record import COEF_FIELDS, load_library_arrays

    ref = _build_cfg(tmp_path, "ref", {"sleep": 0.3, "log": str(tmp_path / "ref.log")})
    r = _hzd("gaits", "build", ref, "--json")
    assert r.returncode == 0, r.stderr
    opts = {"sleep": 0.3, "log": str(tmp_path / "solves.log")}  # ~4 s of solves: most kills land mid-build
    cfg = _build_cfg(tmp_path, "lib", opts)
    rng = random.Random(7)
    bd = tmp_path / "lib.npz.build"
    kills, seen = 0, []
    n_gaits = lambda: len(list(bd.glob("gait_*.npz")))  # noqa: E731
    for _ in range(10):
        # a random moment, cut short once two more gaits are written: at most 20 of the 24 before the last kill,
        # so each kill lands mid-build however fast the machine
        nxt = min(n_gaits() + 2, 23)
        rc, _ = _kill_after(["gaits", "build", cfg], rng.uniform(0.8, 2.5), stop=lambda: n_gaits() >= nxt)
        kills += rc == -9
        seen.append(len(list(bd.glob("gait_*.npz"))))
    r = _hzd("gaits", "build", cfg, "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["solved"] == s["count"] == 24
    assert kills >= 7, f"only {kills} of the 10 builds were killed (gaits seen {seen})"
    print(f"gaits build: {kills} kills, gaits after each: {seen}")
    for g in bd.glob("gait_*.json"):  # no gait solved twice: one success per gait
        assert sum(a["success"] for a in json.loads(g.read_text())["attempts"]) == 1, g
    a, _ = load_library_arrays(tmp_path / "ref.npz")
    b, _ = load_library_arrays(tmp_path / "lib.npz")
    for k in COEF_FIELDS + ("x0", "solved", "vx_axis", "vy_axis"):
        np.testing.assert_array_equal(b[k], a[k], err_msg=k)
    # a resume with other solver options is refused
    cfg2 = _build_cfg(tmp_path, "lib", {**opts, "sleep": 0.0})
    r = _hzd("gaits", "build", cfg2)
    assert r.returncode == 2 and "solver_options" in r.stderr and "Traceback" not in r.stderr, r.stderr
