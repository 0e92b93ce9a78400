"""Bad input to every subcommand: a non-zero exit, ONE line on stderr naming the file / key / value and
what was expected, no traceback, nothing half-written left behind, and the error before any expensive
work (no MJX compile, no IPOPT solve here).

The CLI runs in-process (hzd_jax.cli.main with capsys); a few end-to-end cases use a subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hzd_jax import cli
from hzd_jax.gaitlib.record import COEF_SHAPES

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "gaits" / "cassie_library.npz"
SINGLE = sorted((ROOT / "gaits" / "single").glob("*.npz"))

pytestmark = pytest.mark.skipif(not SHIPPED.exists(), reason="no gaits/cassie_library.npz")


def bad(capsys, argv, *needles, code=None):
    """Run `hzd argv` in-process: non-zero exit, one stderr line containing every needle, no traceback."""
    capsys.readouterr()
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as e:  # argparse's usage errors
        rc = e.code
    err = capsys.readouterr().err
    lines = [s for s in err.splitlines() if s.strip()]
    assert rc not in (0, None), f"exit {rc} for {argv}: {err}"
    if code is not None:
        assert rc == code
    assert "Traceback" not in err, err
    assert len(lines) == 1, f"expected one line on stderr for {argv}, got:\n{err}"
    for n in needles:
        assert str(n) in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


# ----------------------------------------------------------------------------- library files
def _arrays(path=SHIPPED) -> tuple[dict, dict]:
    with np.load(path) as z:
        a = {k: z[k] for k in z.files}
    return a, json.loads(str(a["meta"]))


@pytest.fixture(scope="module")
def libs(tmp_path_factory) -> dict:
    """A valid 3 x 2 library cut from the shipped one, and broken copies of it: name -> path."""
    d = tmp_path_factory.mktemp("libs")
    a, meta = _arrays()
    i, j = slice(6, 9), slice(4, 6)  # vx 0 .. 0.2, vy 0 .. 0.1
    small = {k: (v[i, j] if v.ndim >= 2 and v.shape[:2] == a["solved"].shape else v) for k, v in a.items()}
    small["vx_axis"], small["vy_axis"] = a["vx_axis"][i], a["vy_axis"][j]
    meta = {**meta, "vx_axis": small["vx_axis"].tolist(), "vy_axis": small["vy_axis"].tolist()}

    def write(name, arrays, m=meta):
        arrays = dict(arrays)
        arrays["meta"] = np.array(json.dumps(m))
        p = d / f"{name}.npz"
        np.savez(p, **arrays)
        return p

    out = {"good": write("good", small)}
    raw = out["good"].read_bytes()
    (d / "empty.npz").write_bytes(b"")
    (d / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    flipped = bytearray(raw)
    with zipfile.ZipFile(out["good"]) as zf:  # a bit flipped inside the 'alpha' member's data
        off = zf.getinfo("alpha.npy").header_offset
    n_name, n_extra = np.frombuffer(raw[off + 26: off + 30], "<u2")  # the local header's lengths
    flipped[off + 30 + int(n_name) + int(n_extra) + 200] ^= 0x10
    (d / "bitflip.npz").write_bytes(bytes(flipped))
    (d / "text.npz").write_text("not a zip file\n")
    np.save(d / "bare.npy", np.zeros(3))
    out.update(empty=d / "empty.npz", truncated=d / "truncated.npz", bitflip=d / "bitflip.npz",
               text=d / "text.npz", bare=d / "bare.npy")
    out["shape"] = write("shape", {**small, "alpha": small["alpha"][..., :5]})  # degree 4, not 6
    out["dtype"] = write("dtype", {**small, "u": small["u"].astype(np.int64)})
    nan = small["ddq"].copy()
    nan[1, 0, 0, 3, 2] = np.nan
    out["nan"] = write("nan", {**small, "ddq": nan})
    out["inf_axis"] = write("inf_axis", {**small, "vx_axis": np.array([0.0, np.inf, 0.2])})
    out["axes"] = write("axes", {**small, "vx_axis": small["vx_axis"] + 0.1})  # axes not those of meta
    out["axes_len"] = write("axes_len", {**small, "vy_axis": np.array([0.0, 0.1, 0.2])},
                            {**meta, "vy_axis": [0.0, 0.1, 0.2]})  # 3 vy values, arrays for 2
    out["missing"] = write("missing", {k: v for k, v in small.items() if k != "lam"})
    out["foreign"] = write("foreign", small, {**meta, "model_hash": "0" * 64})
    out["version"] = write("version", small, {**meta, "format_version": 99})
    out["nometa"] = d / "nometa.npz"
    np.savez(out["nometa"], **{k: v for k, v in small.items() if k != "meta"})
    out["folder"] = d / "folder.npz"
    out["folder"].mkdir()
    out["absent"] = d / "absent.npz"
    return out


# (broken library, text its message must hold); every case names the file as well
LIB_CASES = [
    ("absent", "not found"), ("folder", "is a folder"), ("empty", "not a readable .npz"),
    ("truncated", "not a readable .npz"), ("bitflip", "'alpha' is corrupted"), ("text", "not a readable .npz"),
    ("bare", "single NumPy array"), ("shape", "'alpha' has shape (3, 2, 2, 9, 5), expected (3, 2, 2, 9, 7)"),
    ("dtype", "'u' has dtype int64"), ("nan", "'ddq' holds NaN or inf"), ("inf_axis", "finite speeds"),
    ("axes", "but the file's meta says"), ("axes_len", "expected bool of shape (3, 3)"), ("missing", "missing arrays ['lam']"),
    ("foreign", "rebuild the library for this model"), ("version", "format version 99"), ("nometa", "'meta'"),
]


def test_good_library_loads(libs):
    """The oracle for the broken copies: the cut itself is a valid library."""
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.model import assets

    lib, x0 = load_gaits(libs["good"], assets.file_hash())
    assert lib.vx_axis == pytest.approx((0.0, 0.1, 0.2)) and lib.vy_axis == pytest.approx((0.0, 0.1))
    assert x0.shape == (3, 2, 2, 45)


@pytest.mark.parametrize("name,msg", LIB_CASES, ids=[c[0] for c in LIB_CASES])
def test_broken_library_gaits_info(capsys, libs, name, msg):
    bad(capsys, ["gaits", "info", libs[name]], libs[name], msg)


@pytest.mark.parametrize("name,msg", [c for c in LIB_CASES if c[0] not in ("foreign",)],
                         ids=[c[0] for c in LIB_CASES if c[0] not in ("foreign",)])
def test_broken_library_walk(capsys, libs, name, msg):
    bad(capsys, ["walk", "--library", libs[name], "--seconds", "1"], libs[name], msg)


def test_foreign_library_walk(capsys, libs):
    bad(capsys, ["walk", "--library", libs["foreign"], "--seconds", "1"], libs["foreign"], "rebuild the library")


@pytest.mark.parametrize("name", ["truncated", "bitflip", "shape", "nan", "foreign", "missing"])
def test_broken_library_gaits_plot(capsys, libs, tmp_path, name):
    bad(capsys, ["gaits", "plot", libs[name], "--out", tmp_path / "figs"], libs[name])
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())


@pytest.mark.parametrize("name", ["truncated", "bitflip", "shape", "nan", "foreign", "axes", "empty"])
def test_broken_library_sweep(capsys, libs, tmp_path, name):
    out = tmp_path / "run"
    bad(capsys, ["sweep", ROOT / "configs" / "smoke_walk.yaml", "--out", out, "--library", libs[name],
                 "--no-progress"], libs[name], "controller.library")
    assert not out.exists()


@pytest.mark.skipif(not SINGLE, reason="no single gait files")
@pytest.mark.parametrize("how", ["truncated", "nan", "missing"])
def test_broken_single_gait(capsys, tmp_path, how):
    src = SINGLE[0]
    p = tmp_path / f"{how}.npz"
    if how == "truncated":
        p.write_bytes(src.read_bytes()[:1000])
        msg = "not a readable .npz"
    else:
        a, _ = _arrays(src)
        if how == "nan":
            a["alpha"] = a["alpha"].copy()
            a["alpha"][0, 0, 0] = np.nan
            msg = "'alpha' holds non-finite values"
        else:
            del a["x0"]
            msg = "missing arrays ['x0']"
        np.savez(p, **a)
    bad(capsys, ["walk", "--gait", p, "--seconds", "1"], p, msg)
    bad(capsys, ["gait", "plot", p, "--out", tmp_path / "figs"], p, msg)


# ----------------------------------------------------------------------------- command-line numbers
@pytest.mark.parametrize("argv,needles", [
    (["--vx", "nan"], ["--vx", "nan"]), (["--vx", "inf"], ["--vx", "inf"]), (["--vy", "-inf"], ["--vy"]),
    (["--seconds", "inf"], ["--seconds", "inf"]), (["--seconds", "1e9"], ["--seconds", "600"]),
    (["--seconds", "0"], ["--seconds", "(0, 600]"]), (["--seconds", "-1"], ["--seconds", "-1"]),
    (["--seconds", "nan"], ["--seconds"]), (["--vx", "3"], ["(3, 0)", "box", "vx in [-0.6, 1.2]"]),
    (["--vy", "0.5"], ["(0, 0.5)", "vy in [-0.4, 0.4]"]), (["--pd-coupling", "nan"], ["--pd-coupling"]),
    (["--pd-coupling", "2"], ["--pd-coupling"]), (["--kp", "1,2,3"], ["--kp", "9 finite gains"]),
    (["--kd", "nan,1,1,1,1,1,1,1,1"], ["--kd"]), (["--vx", "fast"], ["--vx", "invalid float value"]),
    (["--engine", "bullet"], ["--engine", "invalid choice"]), (["--bogus"], ["unrecognized arguments"]),
])
def test_walk_numbers(capsys, argv, needles):
    bad(capsys, ["walk", *argv], *needles)


def test_walk_outside_a_single_gait(capsys):
    if not SINGLE:
        pytest.skip("no single gait files")
    g = ROOT / "gaits" / "single" / "gait_vx+0.50_vy+0.00.npz"
    bad(capsys, ["walk", "--gait", g, "--vx", "0.0", "--seconds", "1"], "vx in [0.5, 0.5]")


@pytest.mark.parametrize("text,needles", [
    ("", ["not JSON"]), ("[1, 2]", ["segments"]), ('{"segments": []}', ["segments"]),
    ('{"segments": [{"t": 0, "vx": "a", "vy": 0}]}', ["segments[0].vx"]),
    ('{"segments": [{"t": 1, "vx": 0, "vy": 0}]}', ["segments[0].t"]),
    ('{"segments": [{"t": 0, "vx": NaN, "vy": 0}]}', ["segments[0].vx", "finite"]),
    ('{"segments": [{"t": 0, "vx": 0, "vy": 0}, {"t": 2, "vx": 5, "vy": 0}]}', ["segments", "(5, 0)", "box"]),
])
def test_walk_schedule(capsys, tmp_path, text, needles):
    p = tmp_path / "sched.json"
    p.write_text(text)
    bad(capsys, ["walk", "--schedule", p, "--seconds", "1"], p, *needles)


@pytest.mark.parametrize("seconds", ["-1", "0", "inf", "nan", "1e9"])
def test_stand_seconds(capsys, seconds):
    bad(capsys, ["stand", "--seconds", seconds, "--engine", "mujoco"], "--seconds", seconds if seconds != "1e9" else "600")


@pytest.mark.parametrize("argv,needles", [
    (["--vx", "nan", "--vy", "0"], ["--vx", "nan"]), (["--vx", "0", "--vy", "inf"], ["--vy", "inf"]),
    (["--vx", "0", "--vy", "0", "--max-iter", "0"], ["--max-iter", "0"]),
    (["--vx", "0", "--vy", "0", "--max-seconds", "-5"], ["--max-seconds", "-5"]),
    (["--vx", "0", "--vy", "0", "--max-seconds", "nan"], ["--max-seconds"]),
])
def test_gait_optimize_numbers(capsys, tmp_path, argv, needles):
    bad(capsys, ["gait", "optimize", *argv, "--out", tmp_path / "g.npz"], *needles)
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------- output paths
def _file(tmp_path) -> Path:
    f = tmp_path / "a_file"
    f.write_text("x")
    return f


def test_output_paths(capsys, tmp_path):
    f = _file(tmp_path)
    d = tmp_path / "a_dir"
    d.mkdir()
    cases = [
        (["walk", "--seconds", "1", "--out", d], [d, "is a folder"]),
        (["walk", "--seconds", "1", "--out", f / "rec.npz"], [f, "is a file, expected a folder"]),
        (["walk", "--seconds", "1", "--plots", f], [f, "is a file, expected a folder"]),
        (["gait", "optimize", "--vx", "0", "--vy", "0", "--out", d], [d, "is a folder"]),
        (["gait", "optimize", "--vx", "0", "--vy", "0", "--out", f / "sub" / "g.npz"], [f, "is a file"]),
        (["gait", "plot", SINGLE[0] if SINGLE else f, "--out", f], [f, "is a file"]),
        (["gaits", "plot", SHIPPED, "--out", f], [f, "is a file"]),
        (["sweep", ROOT / "configs" / "smoke_stand.yaml", "--out", f], [f, "is a file"]),
        (["model", "build", "--urdf", f, "--out", f], [f, "is a file"]),
    ]
    for argv, needles in cases:
        bad(capsys, argv, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_dir", "a_file"] and not any(d.iterdir())


def test_output_not_writable(capsys, tmp_path, monkeypatch):
    """A read-only folder (simulated through os.access: root may write anywhere)."""
    from hzd_jax.commands import _checks

    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(_checks.os, "access", lambda p, m: False if Path(p) == ro else real(p, m))
    for argv in (["walk", "--seconds", "1", "--out", ro / "r.npz"],
                 ["gait", "optimize", "--vx", "0", "--vy", "0", "--out", ro / "g.npz"],
                 ["sweep", ROOT / "configs" / "smoke_stand.yaml", "--out", ro / "run"],
                 ["gaits", "plot", SHIPPED, "--out", ro]):
        bad(capsys, argv, ro, "not writable")
    assert not any(ro.iterdir())


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_output_not_writable_for_real(capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        bad(capsys, ["walk", "--seconds", "1", "--out", ro / "r.npz"], ro, "not writable")
    finally:
        ro.chmod(0o700)


def test_gait_optimize_out_fails_before_the_solve(tmp_path):
    """End to end: the --out error comes before IPOPT (fast) and leaves no .part."""
    d = tmp_path / "d"
    d.mkdir()
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", "gait", "optimize", "--vx", "0", "--vy", "0",
                        "--out", str(d)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert str(d) in r.stderr and r.stdout == "" and not any(d.iterdir())
    assert not list(tmp_path.glob("**/*.part"))


# ----------------------------------------------------------------------------- config files
SWEEP_CASES = [
    ("", ["empty config file"]),
    ("name: a\nname: b\n", ["'name' given twice"]),
    ("name: [unclosed\n", ["could not be parsed"]),
    ("- 1\n- 2\n", ["expected a mapping"]),
    ("bogus_key: 1\n", ["bogus_key"]),
    ("duration: fast\n", ["duration"]),
    ("duration: .nan\n", ["duration"]),
    ("duration: .inf\n", ["duration"]),
    ("duration: -1\n", ["duration"]),
    ("chunk_size: 0\n", ["chunk_size"]),
    ("grid:\n  push.force: [0, .nan]\n", ["push.force"]),
    ("grid:\n  plant.mass_scale: [-1]\n", ["plant.mass_scale"]),
    ("grid:\n  no.such: [1]\n", ["no.such", "unknown parameter"]),
    ("controller: {kind: walking, library: /nonexistent/lib.npz}\n", ["controller.library", "/nonexistent/lib.npz"]),
    ("controller: {kind: flying}\n", ["controller"]),
    ("controller: {kind: walking}\ngrid:\n  command.vx: [0.0, 3.0]\n",
     ["key 'grid.command.vx'", "vx = 3 m/s is outside the gait library's box vx in [-0.6, 1.2]"]),
    ("controller: {kind: walking}\njoystick: {vx: [0.0, 0.5], vy: [-0.6, 0.0]}\n",
     ["key 'joystick.vy'", "vy = -0.6 m/s is outside the gait library's box vy in [-0.4, 0.4]"]),
]


@pytest.mark.parametrize("text,needles", SWEEP_CASES, ids=[f"sweep{i}" for i in range(len(SWEEP_CASES))])
def test_sweep_config(capsys, tmp_path, text, needles):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    out = tmp_path / "run"
    bad(capsys, ["sweep", p, "--out", out, "--no-progress"], p, *needles)
    assert not out.exists()


def test_sweep_config_files(capsys, tmp_path):
    out = tmp_path / "run"
    bad(capsys, ["sweep", tmp_path / "none.yaml", "--out", out], "none.yaml", "not found")
    bad(capsys, ["sweep", tmp_path, "--out", out], tmp_path)
    t = tmp_path / "c.toml"
    t.write_text("")
    bad(capsys, ["sweep", t, "--out", out], t, "empty config file")
    j = tmp_path / "c.json"
    j.write_text("{")
    bad(capsys, ["sweep", j, "--out", out], j, "could not be parsed")
    x = tmp_path / "c.ini"
    x.write_text("a=1")
    bad(capsys, ["sweep", x, "--out", out], x, "unknown config format")
    assert not out.exists()


def test_sweep_too_big(capsys, tmp_path, monkeypatch):
    """10 million rollouts, or chunk_size 200000 for one rollout: refused before anything is allocated."""
    from hzd_jax.lab import limits

    monkeypatch.setattr(limits, "host_memory_bytes", lambda: 16 * 10 ** 9)
    monkeypatch.setattr(limits, "device_memory_bytes", lambda: 16 * 10 ** 9)
    big = tmp_path / "big.yaml"
    big.write_text("controller: {kind: stand}\ngrid:\n  push.force: [0, 40]\n"
                   "random:\n  n: 5000000\n  axes:\n    plant.friction: {dist: uniform, low: 0.4, high: 1.2}\n")
    wide = tmp_path / "wide.yaml"
    wide.write_text("controller: {kind: stand}\nchunk_size: 200000\n")
    out = tmp_path / "run"
    bad(capsys, ["sweep", big, "--out", out], big, "10000000 rollouts", "GB of host memory")
    bad(capsys, ["sweep", wide, "--out", out], wide, "'chunk_size': 200000", "expected a chunk_size of at most")
    assert not out.exists()
    assert limits.count_rollouts(__import__("hzd_jax.lab.config", fromlist=["x"]).load_config(big)) == 10 ** 7


def test_sweep_run_dir(capsys, tmp_path):
    """A non-empty --out without --resume; a --resume with another config or library: refused first."""
    from hzd_jax.lab.config import load_config, resolved

    cfg_path = ROOT / "configs" / "smoke_walk.yaml"
    run = tmp_path / "run"
    run.mkdir()
    (run / "stray.txt").write_text("x")
    bad(capsys, ["sweep", cfg_path, "--out", run], run, "--resume")
    bad(capsys, ["sweep", cfg_path, "--out", run, "--resume"], "config.json", "not a sweep run directory")
    cfg = resolved(load_config(cfg_path))
    (run / "config.json").write_text(json.dumps({**cfg, "seed": 99}))
    bad(capsys, ["sweep", cfg_path, "--out", run, "--resume"], "config.json", "['seed']", "same config")
    (run / "config.json").write_text(json.dumps(cfg))
    (run / "run.json").write_text(json.dumps({"library_hash": "f" * 64}))
    bad(capsys, ["sweep", cfg_path, "--out", run, "--resume"], "cassie_library.npz", "library changed", "ffffffffffff")
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "run.json", "stray.txt"]


@pytest.mark.parametrize("text,needles", [
    ("", ["empty config file"]), ("workers: 1\nworkers: 2\n", ["'workers' given twice"]),
    ("grid: [unclosed\n", ["could not be parsed"]), ("- 1\n", ["expected a mapping"]),
    ("grid:\n  vx: [0, 0.1, 0.1]\n  vy: [0, 0, 0.1]\nbogus: 1\n", ["bogus"]),
    ("grid:\n  vx: [0, .nan, 0.1]\n  vy: [0, 0, 0.1]\n", ["grid.vx"]),
    ("grid:\n  vx: fast\n  vy: [0, 0, 0.1]\n", ["grid.vx"]),
    ("grid:\n  vx: [0, 0.1, 0.1]\n  vy: [0, 0, 0.1]\nworkers: -3\n", ["workers"]),
])
def test_gaits_config(capsys, tmp_path, text, needles):
    p = tmp_path / "lib.yaml"
    p.write_text(text)
    for sub in ("build", "status"):
        bad(capsys, ["gaits", sub, p], p, *needles)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["lib.yaml"]


def test_gaits_config_missing_and_workers(capsys, tmp_path):
    bad(capsys, ["gaits", "build", tmp_path / "none.yaml"], "none.yaml", "not found")
    bad(capsys, ["gaits", "status", tmp_path / "none.yaml"], "none.yaml", "not found")
    p = tmp_path / "lib.yaml"
    p.write_text(f"grid:\n  vx: [0, 0.1, 0.1]\n  vy: [0, 0, 0.1]\nout: {tmp_path / 'l.npz'}\n")
    bad(capsys, ["gaits", "build", p, "--workers", "-1"], "--workers", "-1")
    bad(capsys, ["gaits", "build", p, "--workers", "two"], "--workers", "invalid int value")


# ----------------------------------------------------------------------------- run directories
def _half_run(tmp_path) -> Path:
    """A run directory as a kill -9 leaves it: config, manifest, one of two chunks, no results."""
    from hzd_jax.lab.config import load_config, resolved

    run = tmp_path / "half"
    (run / "chunks").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps(resolved(load_config(ROOT / "configs" / "smoke_stand.yaml"))))
    (run / "manifest.json").write_text(json.dumps({"chunks": [{"id": 0}, {"id": 1}]}))
    (run / "run.json").write_text(json.dumps({"config_file": "configs/smoke_stand.yaml", "library_hash": None}))
    (run / "chunks" / "chunk_00000.parquet").write_bytes(b"")
    return run


def test_report_and_render_run_dirs(capsys, tmp_path):
    f = _file(tmp_path)
    half = _half_run(tmp_path)
    empty = tmp_path / "empty_run"
    empty.mkdir()
    bogus = tmp_path / "bogus_run"
    bogus.mkdir()
    (bogus / "config.json").write_text("{not json")
    for sub in (["report"], ["render"]):
        bad(capsys, [*sub, tmp_path / "none"], tmp_path / "none", "not found")
        bad(capsys, [*sub, f], f, "is a file")
        bad(capsys, [*sub, empty], empty, "no config.json")
        bad(capsys, [*sub, bogus], bogus / "config.json", "unreadable")
        bad(capsys, [*sub, half], half, "1 of 2 chunks", "hzd sweep configs/smoke_stand.yaml", "--resume")
    assert not (half / "report").exists() and not (half / "render").exists()


def test_render_without_trajectories(capsys, tmp_path):
    from hzd_jax.lab.sweep import table_path, write_table

    run = _half_run(tmp_path)
    write_table(table_path(run / "results"), {"rollout": np.arange(3), "survived": np.ones(3, bool)})
    line = bad(capsys, ["render", run], run, "no stored trajectories")
    assert "EGL" not in line and "egl" not in line
    bad(capsys, ["render", run, "--which", "all"], "--which", "invalid choice")


# ----------------------------------------------------------------------------- other subcommands
def test_model_build(capsys, tmp_path):
    bad(capsys, ["model", "build", "--urdf", tmp_path / "none.urdf"], "none.urdf", "not found")
    bad(capsys, ["model"], "required")
    bad(capsys, ["model", "info", "--bogus"], "unrecognized arguments: --bogus")


def test_unknown_subcommand(capsys):
    bad(capsys, ["fly"], "invalid choice: 'fly'")


def test_json_line_is_strict():
    """NaN / inf in a summary become null: the --json line parses with a strict parser."""
    from hzd_jax.commands._output import json_line

    s = json_line({"a": float("nan"), "b": [np.float32(np.inf), 1.5], "c": np.array([1.0, np.nan]), "d": np.int64(3)})
    assert json.loads(s, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}")) == \
        {"a": None, "b": [None, 1.5], "c": [1.0, None], "d": 3}


# ----------------------------------------------------------------------------- end to end (subprocesses)
def test_end_to_end_one_line_and_quiet(tmp_path):
    """Real processes: a broken library and a bad number each give one stderr line, no traceback, and
    nothing on stdout (MJX's 'Failed to import warp' lines included)."""
    p = tmp_path / "t.npz"
    p.write_bytes(SHIPPED.read_bytes()[:5000])
    for argv, needle in ((["walk", "--library", str(p), "--seconds", "1", "--json"], str(p)),
                         (["walk", "--vx", "nan", "--json"], "--vx")):
        r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", *argv], capture_output=True, text=True,
                           timeout=300, cwd=ROOT)
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1 and needle in r.stderr
        assert r.stdout == ""


def test_mjx_import_is_quiet():
    r = subprocess.run([sys.executable, "-c", "import hzd_jax\nfrom mujoco import mjx\nprint('done')"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0 and r.stdout == "done\n" and "warp" not in r.stderr.lower(), (r.stdout, r.stderr)


def test_coef_shapes_cover_every_field():
    """The validator checks every coefficient field of the contract (a new field must be added there)."""
    from hzd_jax.gaitlib import record

    assert set(COEF_SHAPES) == set(record.COEF_FIELDS)


def test_compare_and_tune(capsys, tmp_path):
    """The subcommands added beside this suite: hzd compare (run directories) and hzd tune (its config)."""
    half = _half_run(tmp_path)
    bad(capsys, ["compare", tmp_path / "none", half], tmp_path / "none", "no results")
    bad(capsys, ["compare", half], "at least two run directories")
    out = tmp_path / "t"
    for text, needle in (("", "empty config file"), ("a: 1\na: 2\n", "'a' given twice"), ("bogus: 1\n", "key 'params': Field required")):
        p = tmp_path / "tune.yaml"
        p.write_text(text)
        bad(capsys, ["tune", p, "--out", out], p, needle)
    bad(capsys, ["tune", tmp_path / "none.yaml", "--out", out], "none.yaml", "not found")
    assert not out.exists()
