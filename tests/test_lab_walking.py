"""The walking controller in the robustness lab: its config section (defaults, one-line errors naming
file / key / expectation), the library path and its override, per-robot initial states from the gait's
x0, and (slow: the walking rollout compiles for about 2 minutes on a 2-core CPU with a cold cache) a
tiny walking sweep end to end with the library hash in every row, per-robot results independent of
the batch's composition, and a refused resume after the library changed.

Gait file: gaits/single/gait_vx+0.50_vy+0.00.npz (a 1 x 1 library) until gaits/cassie_library.npz exists.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from hzd_jax.lab import config, plant, sweep
from hzd_jax.lab.config import ConfigError, load_config

from .test_lab_config import _write, assert_config_error

REPO = Path(__file__).resolve().parents[1]
GAIT = "gaits/single/gait_vx+0.50_vy+0.00.npz"
WALK_CONFIGS = ("smoke_walk.yaml", "walk_robustness.yaml", "walk_mass.yaml", "walk_robustness_cpu.yaml", "walk_envelope.yaml",
                "walk_envelope_kp15.yaml", "walk_envelope_kd2.yaml", "walk_envelope_kp15_kd2.yaml")


def _gait_model_mismatch() -> str | None:
    """Why the gait file cannot drive the current robot model (None if it can): the lab refuses a gait
    built for another model (e.g. while the model has changed and the gaits are being re-solved)."""
    from hzd_jax.gaitlib.record import GaitRecord
    from hzd_jax.model import assets

    built = GaitRecord.load(REPO / GAIT).meta.get("model_hash")
    now = assets.file_hash()
    if built is not None and built != now:
        return f"{GAIT} was built for model {built[:12]}..., the robot model is now {now[:12]}...: re-solve it"
    return None


def _walking(**kw) -> config.SweepConfig:
    return config.from_dict({"controller": {"kind": "walking", "library": GAIT}, **kw})


# ------------------------------------------------------------------ config (no compilation)
def test_config_section_overrides_the_controllers_params(mj_model, tmp_path):
    """The config section holds no defaults of its own: unset fields keep Params.default (the one source),
    set fields, the preset and a parameter file override it, in that order."""
    import json as json_

    from hzd_jax.control.controller import PAPER_KD, Params
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.lab.controller import walking_params

    nominal = Params.default(NominalModel.from_mjmodel(mj_model))
    assert all(getattr(config.WalkingControllerConfig(), f.name, None) is None
               for f in dataclasses.fields(Params) if f.name != "command")
    ours = walking_params(config.WalkingControllerConfig(), nominal)
    for f in dataclasses.fields(Params):
        np.testing.assert_array_equal(np.asarray(getattr(ours, f.name)), np.asarray(getattr(nominal, f.name)), err_msg=f.name)
    kp = tuple(float(i) for i in range(1, 10))
    pfile = tmp_path / "p.json"
    pfile.write_text(json_.dumps({"params": {"controller.kd[pelvis_roll]": 30.0, "fp_kd": [0.1, 0.3], "kp": [5] * 9}}))
    c = config.WalkingControllerConfig(kp=kp, acc_ki=(0.5, 0.25), stance_foot_pd=1.0, foot_moment_cap=0.8,
                                       pd_coupling=1.0, params_file=str(pfile))
    p = walking_params(c, nominal)
    assert float(p.foot_moment_cap) == pytest.approx(0.8) and float(p.pd_coupling) == 1.0
    np.testing.assert_array_equal(np.asarray(p.kp), kp)  # the config's field wins over the file
    assert np.asarray(p.kd).tolist() == [30.0] + list(PAPER_KD[1:])  # the file's element
    assert np.asarray(p.fp_kd).tolist() == pytest.approx([0.1, 0.3])
    assert np.asarray(p.acc_ki).tolist() == [0.5, 0.25] and float(p.stance_foot_pd) == 1.0
    pfile.write_text(json_.dumps({"params": {"controller.kd[nose]": 1.0}}))
    with pytest.raises(ConfigError, match=r"unknown element 'nose'"):
        walking_params(c, nominal)
    with pytest.raises(ConfigError, match=r"unknown preset 'fast'; expected one of \['paper', 'robust', 'robust_cpu', 'robust_mismatch', 'robust_push'\]"):
        walking_params(config.WalkingControllerConfig(preset="fast"), nominal)
    # a preset and a file whose preset_of is the same preset: its whole-field scales apply once
    robust = walking_params(config.WalkingControllerConfig(preset="robust"), nominal)
    pfile.write_text(json_.dumps({"preset_of": "robust", "params": {}}))
    both = walking_params(config.WalkingControllerConfig(preset="robust", params_file=str(pfile)), nominal)
    for f in dataclasses.fields(Params):
        np.testing.assert_array_equal(np.asarray(getattr(both, f.name)), np.asarray(getattr(robust, f.name)), err_msg=f.name)
    assert not np.allclose(np.asarray(robust.kp), np.asarray(nominal.kp))


@pytest.mark.parametrize("text, key, expected", [
    ("controller: {kind: walking, kp: [1, 2, 3]}\n", "'controller.kp'", "at least 9 items"),
    ("controller: {kind: walking, kd: [1, 1, 1, 1, -1, 1, 1, 1, 1]}\n", "'controller.kd[4]'", "greater than or equal to 0"),
    ("controller: {kind: walking, fp_kp: [0.1]}\n", "'controller.fp_kp'", "2 items"),
    ("controller: {kind: walking, acc_kv: [0.8, abc]}\n", "'controller.acc_kv[1]'", "valid number"),
    ("controller: {kind: walking, acc_decay: 1.5}\n", "'controller.acc_decay'", "less than or equal to 1"),
    ("controller: {kind: walking, libary: x.npz}\n", "'controller.libary'", "unknown key; expected one of ['acc_decay'"),
    ("controller: {kind: walking, library: ''}\n", "'controller.library'", "at least 1 character"),
    ("controller: {kind: walking, stance_foot_pd: maybe}\n", "'controller.stance_foot_pd'", "valid number"),
    ("grid:\n  controller.kp[nose]: [1]\ncontroller: {kind: walking}\n", "'grid.controller.kp[nose]'", "unknown element 'nose'"),
    ("grid:\n  controller.fp_kd[y]: [-1]\ncontroller: {kind: walking}\n", "'grid.controller.fp_kd[y][0]'", "in [0, 5]"),
    ("fixed: {controller.kp: 3}\ncontroller: {kind: walking}\n", "'fixed.controller.kp'", "controller.kp[<element>]"),
    ("grid:\n  controller.acc_decay[0]: [1]\ncontroller: {kind: walking}\n", "'grid.controller.acc_decay[0]'", "is a scalar"),
    ("controller: {kind: walking, foot_moment_cap: 1.5}\n", "'controller.foot_moment_cap'", "less than or equal to 1"),
    ("controller: {kind: walking, pd_coupling: -0.5}\n", "'controller.pd_coupling'", "greater than or equal to 0"),
    ("controller: {kind: stand, kp: [1, 1, 1, 1, -1]}\n", "'controller.kp[4]'", "greater than or equal to 0"),
    ("controller: {kind: running}\n", "'controller'", "'stand', 'walking'"),
])
def test_bad_walking_config_names_file_key_expected(tmp_path, text, key, expected):
    assert_config_error(_write(tmp_path, text), key, expected)


def test_walking_accepts_speed_commands():
    cfg = _walking(grid={"command.vx": [0.0, 0.5]}, joystick=None)
    assert cfg.controller.kind == "walking" and cfg.n_rollouts() == 2
    cfg = config.from_dict({"controller": {"kind": "walking"}, "joystick": {"hold": 1.0, "vx": [0, 1], "vy": [-0.2, 0.2]}})
    assert cfg.controller.library == config.DEFAULT_LIBRARY == "gaits/cassie_library.npz"


def test_shipped_walk_configs():
    for name in WALK_CONFIGS:
        cfg = load_config(REPO / "configs" / name)
        assert cfg.controller.kind == "walking" and cfg.controller.library == "gaits/cassie_library.npz"
        for ax, (lo, hi) in (("command.vx", (-0.6, 1.2)), ("command.vy", (-0.4, 0.4))):  # the library's box
            vals = cfg.grid.get(ax) or [cfg.fixed.get(ax, 0.0)]  # swept, or fixed (default 0)
            assert lo <= min(vals) and max(vals) <= hi
    smoke = load_config(REPO / "configs" / "smoke_walk.yaml")
    assert 32 <= smoke.n_rollouts() <= 64 and 4 <= smoke.duration <= 6
    assert sweep.plan(smoke, sweep.samples(smoke)).__len__() == 1  # one chunk, one compiled rollout
    big = load_config(REPO / "configs" / "walk_robustness.yaml")
    assert big.n_rollouts() >= 1000 and big.duration == 10.0
    env, env15, envd2 = (load_config(REPO / "configs" / n) for n in ("walk_envelope.yaml", "walk_envelope_kp15.yaml",
                                                                     "walk_envelope_kd2.yaml"))
    assert env.n_rollouts() == 3078 and len(sweep.plan(env, sweep.samples(env))) == 3  # one scene: one compile
    assert max(env.grid["command.vx"]) <= 0.9  # stays on the heightfield for the 10 s
    # the K_p x 1.5 and K_d x 2 variants draw the same samples (paired comparison) and differ only in the gains
    assert sweep.samples(env) == sweep.samples(env15) == sweep.samples(envd2)
    from hzd_jax.control.controller import PAPER_KD, PAPER_KP

    assert env15.controller.kp == tuple(1.5 * k for k in PAPER_KP) and env15.controller.kd is None
    assert envd2.controller.kd == tuple(2 * k for k in PAPER_KD) and envd2.controller.kp is None
    assert env.controller.kp is None and env.controller.kd is None
    both = load_config(REPO / "configs" / "walk_envelope_kp15_kd2.yaml")
    assert sweep.samples(both) == sweep.samples(env)
    assert (both.controller.kp, both.controller.kd) == (env15.controller.kp, envd2.controller.kd)


def test_library_paths_resolve_against_the_repository(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert config.resolve_library(GAIT) == REPO / GAIT
    assert config.resolve_library(str(tmp_path / "x.npz")) == tmp_path / "x.npz"
    # a command-line path is relative to the working directory, stored relative to the repository
    cfg = _walking()
    assert config.with_library(cfg, REPO / GAIT).controller.library == GAIT
    (tmp_path / "g.npz").write_bytes(b"")
    assert config.with_library(cfg, "g.npz").controller.library == str(tmp_path / "g.npz")
    with pytest.raises(ConfigError, match=r"--library: .*'walking'.*'stand'"):
        config.with_library(config.SweepConfig(), GAIT)


def test_missing_library_stops_before_the_run(tmp_path, capsys, monkeypatch):
    from hzd_jax.cli import main

    p = _write(tmp_path, "controller: {kind: walking, library: gaits/no_such_library.npz}\n")
    out = tmp_path / "run"
    assert main(["sweep", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p) in err[0] and "'controller.library'" in err[0] and "not found" in err[0], err
    assert not out.exists()
    # a gait built for another robot model: refused before anything is written
    from hzd_jax.model import assets

    p2 = _write(tmp_path, f"controller: {{kind: walking, library: {GAIT}}}\n", "d.yaml")
    with monkeypatch.context() as mp:
        mp.setattr(assets, "file_hash", lambda path=None: "f" * 64)
        assert main(["sweep", str(p2), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p2) in err[0] and "'controller.library'" in err[0] and "was built for model" in err[0], err
    assert not out.exists()
    # the stand controller reads no library
    assert sweep.library_of(config.SweepConfig()) == (None, None)
    path, h = sweep.library_of(_walking())
    assert path == REPO / GAIT and h == hashlib.sha256((REPO / GAIT).read_bytes()).hexdigest()


def test_gait_for_another_model_is_refused(mj_model, monkeypatch):
    from hzd_jax.gaitlib.record import GaitFileError
    from hzd_jax.lab.controller import make_walking
    from hzd_jax.model import assets

    monkeypatch.setattr(assets, "file_hash", lambda path=None: "f" * 64)
    with pytest.raises(GaitFileError, match="was built for model"):
        make_walking(_walking().controller, mj_model)


def test_initial_states_are_the_gaits_x0(mj_model):
    """The walking spec starts each robot at its gait's x0 (left stance, tau = 0), raised onto the step
    where it stands on one; the standing controller keeps the keyframe at rest."""
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.control.lab_adapter import make_walking_spec

    spec = make_walking_spec(mj_model, REPO / GAIT)  # (the lab's make_walking also checks the model hash)
    assert spec.library_hash == hashlib.sha256((REPO / GAIT).read_bytes()).hexdigest()
    _, x0s = load_gaits(REPO / GAIT)
    q, v = spec.initial_state(np.array([0.3, -0.1]))
    np.testing.assert_allclose(q, x0s[0, 0, 0, :23], atol=1e-12)
    np.testing.assert_array_equal(v, x0s[0, 0, 0, 23:])
    # per robot, onto its terrain: a 5 cm step-up under the robot (edge behind both feet) lifts it by 5 cm
    base = {k: s.default for k, s in config.PARAMS.items()}
    ps = [dict(base), dict(base, **{"terrain.kind": "step", "terrain.step_height": 0.05, "terrain.step_distance": -0.9})]
    qs = plant.initial_qpos(mj_model, ps, np.stack([q, q]))
    np.testing.assert_allclose(qs[0], q)
    assert qs[1, 2] == pytest.approx(q[2] + 0.05) and np.array_equal(qs[1, 3:], q[3:])
    # the standing default is unchanged
    np.testing.assert_allclose(plant.initial_qpos(mj_model, ps[:1])[0], mj_model.key("stand").qpos)


# ------------------------------------------------------------------ a walking sweep end to end (slow)
TEXT = f"""
name: walk_test
seed: 3
duration: 0.3
chunk_size: 2
record_hz: 100
controller:
  kind: walking
  library: gaits/cassie_library.npz   # overridden by --library
fixed: {{push.time: 0.05, push.duration: 0.1, push.direction: 90}}
grid:
  command.vx: [0.5, 0.2]
random:
  n: 1
  axes:
    plant.mass_scale: {{dist: uniform, low: 0.9, high: 1.1}}
    push.force: {{dist: uniform, low: 0, high: 100}}
    sensing.qvel_noise: {{dist: uniform, low: 0.0, high: 0.05}}
"""


@pytest.fixture(scope="module")
def walk_run(tmp_path_factory):
    from hzd_jax.cli import main

    why = _gait_model_mismatch()
    if why:
        pytest.skip(why)

    root = tmp_path_factory.mktemp("walk")
    cfg_path = root / "walk_test.yaml"
    cfg_path.write_text(TEXT)
    out = root / "run"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["sweep", str(cfg_path), "--out", str(out), "--library", str(REPO / GAIT), "--json",
                     "--no-progress"]) == 0
    summary = json.loads(buf.getvalue().strip().splitlines()[-1])
    cfg = config.with_library(load_config(cfg_path), REPO / GAIT)
    return cfg_path, cfg, out, sweep.read_table(sweep.table_path(out / "results")), summary


@pytest.mark.slow
def test_walking_sweep_records_library_and_starts_at_x0(walk_run, capsys):
    from hzd_jax.cli import main

    cfg_path, cfg, out, t, s = walk_run
    assert s["rollouts"] == 2 and s["nan_rollouts"] == 0
    digest = hashlib.sha256((REPO / GAIT).read_bytes()).hexdigest()
    assert list(t["library_hash"]) == [digest, digest]
    meta = json.loads((out / "run.json").read_text())
    assert meta["controller"] == "walking" and meta["library_hash"] == digest
    assert meta["library_file"] == str(REPO / GAIT)
    stored = json.loads((out / "config.json").read_text())
    assert stored["controller"]["library"] == GAIT and stored == config.resolved(cfg)
    np.testing.assert_array_equal(t["command.vx"], [0.5, 0.2])
    assert np.isfinite(t["out_rmse"]).all() and np.isfinite(t["vel_rmse"]).all()
    # the stored rollouts start at the gait's x0 (first frame: after 10 control steps)
    from hzd_jax.control.gaits import load_gaits

    _, x0s = load_gaits(REPO / GAIT)
    z = np.load(out / "trajectories.npz")
    for w in ("worst", "best"):
        assert np.abs(z[f"{w}/qpos"][0, :3] - x0s[0, 0, 0, :3]).max() < 0.02
        assert np.abs(z[f"{w}/qvel"][0, :2] - x0s[0, 0, 0, 23:25]).max() < 0.3
    # resume: the same --library skips everything; another library (or none) is refused
    assert main(["sweep", str(cfg_path), "--out", str(out), "--resume", "--library", str(REPO / GAIT), "--json",
                 "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["chunks_skipped"] == 1
    assert main(["sweep", str(cfg_path), "--out", str(out), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err  # the config file's gaits/cassie_library.npz: missing, or another config
    assert "'controller.library'" in err or "['controller']" in err, err
    other = config.with_library(cfg, REPO / "gaits/single/gait_vx+0.00_vy+0.00.npz")
    with pytest.raises(ValueError, match=r"differs .*\['controller'\]"):
        sweep.run_sweep(other, out, resume=True, progress=False)


@pytest.mark.slow
def test_walking_library_change_refuses_resume(walk_run, tmp_path):
    _, cfg, out, _, _ = walk_run
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    meta = json.loads((d / "run.json").read_text())
    meta["library_hash"] = "0" * 64  # as if the gait file had been re-solved since
    (d / "run.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="gait library changed since this run started"):
        sweep.run_sweep(cfg, d, resume=True, progress=False)


@pytest.mark.slow
def test_walking_results_independent_of_batch(walk_run):
    """The rows of the sweep equal the same robots run in other batch compositions (swapped lanes, and
    each robot next to a copy of itself): a robot's result depends on its own parameters only."""
    from hzd_jax.sim import metrics as metrics_mod

    _, cfg, _, t, _ = walk_run
    g = sweep._Group(cfg, "plane")  # same shapes: the compiled rollout comes from the persistent cache
    ss = sweep.samples(cfg)
    cols = ("survived", "fail_time", "vel_rmse", "out_rmse", "tau_rms", "energy", "distance", "steps", "slip",
            "height_min", "tilt_max_deg")

    def run(rids):
        mx, in_axes, dxb, robot, mass = g.inputs(rids, ss, sweep.seeds(cfg)["noise"])
        met, _ = g(mx, in_axes, dxb, robot)
        met = {f.name: np.asarray(getattr(met, f.name)) for f in dataclasses.fields(met)}
        return metrics_mod.finalize(met, cfg.duration, mass)

    for rids in ([1, 0], [0, 0], [1, 1]):
        r = run(rids)
        for lane, rid in enumerate(rids):
            for c in cols:
                np.testing.assert_allclose(r[c][lane], t[c][rid], rtol=1e-5, atol=1e-6, err_msg=f"{rids} {c}")
