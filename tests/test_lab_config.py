"""Sweep configs: typed loading, one clear error per bad file (file, key, expected), sampling and chunk plans."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hzd_jax.lab import config, sweep
from hzd_jax.lab.config import ConfigError, load_config

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "smoke_stand.yaml"
#: The sweep configs shipped in configs/ (other files there belong to other tools).
SWEEP_CONFIGS = ("smoke_stand.yaml", "stand_robustness.yaml", "smoke_walk.yaml", "walk_robustness.yaml", "walk_mass.yaml", "walk_robustness_cpu.yaml",
                 "walk_envelope.yaml", "walk_envelope_kp15.yaml", "walk_envelope_kd2.yaml",
                 "walk_envelope_kp15_kd2.yaml", "walk_push.yaml", "walk_push_cpu.yaml",
                 "walk_robustness_heavy_cpu.yaml")


def _write(tmp_path, text: str, name: str = "c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_configs_load():
    for name in SWEEP_CONFIGS:
        cfg = load_config(REPO / "configs" / name)
        assert cfg.n_rollouts() >= 1
    cfg = load_config(SMOKE)
    assert cfg.n_rollouts() == 64
    r = config.resolved(cfg)
    assert r["failure"]["min_height"] == 0.55 and r["controller"]["kind"] == "stand"


@pytest.mark.parametrize("text, key, expected", [
    ("duration: 1.0\nbogus: 3\n", "'bogus'", "unknown key; expected one of"),
    ("failure: {min_heigth: 0.5}\n", "'failure.min_heigth'", "['joint_limit_margin', 'max_speed', 'max_tilt_deg', 'min_height']"),
    ("duration: abc\n", "'duration'", "valid number"),
    ("duration: -1\n", "'duration'", "greater than 0"),
    ("grid: {plant.mass_scale: [1.0, -1.0]}\n", "'grid.plant.mass_scale[1]'", "a number in (0, 10]"),
    ("grid: {plant.mass: [1.0]}\n", "'grid.plant.mass'", "unknown parameter"),
    ("fixed: {sensing.delay: 2.5}\n", "'fixed.sensing.delay'", "an integer in [0, 20]"),
    ("fixed: {terrain.kind: lava}\n", "'fixed.terrain.kind'", "one of ['flat', 'slope', 'step', 'rough']"),
    ("random: {n: 4, axes: {push.force: {dist: uniform, low: 0, high: -5}}}\n", "'random.axes.push.force.high'", "a number in [0, 2000]"),
    ("random: {n: 4, axes: {push.force: {dist: gamma, low: 0}}}\n", "'random.axes.push.force'", "tag"),
    ("grid: {command.vx: [0.0, 0.5]}\n", "'grid.command.vx'", "the 'stand' controller holds still"),
    ("fixed: {push.force: 10}\ngrid: {push.force: [1, 2]}\n", "'grid.push.force'", "also set in 'fixed.push.force'"),
    ("record_hz: 300\n", "'record_hz'", "divides 1000"),
    ("record_hz: 0\n", "'record_hz'", "greater than 0"),
    ("1: 2\n", "key 1", "unknown key"),
    ("controller: {kind: running}\n", "'controller'", "kind"),
    ("factors: {plant.mass_scale: []}\n", "'factors.plant.mass_scale'", "non-empty list"),
    ("factors: {plant.mass_scale: [1.0, 0]}\n", "'factors.plant.mass_scale[1]'", "a number in (0, 10]"),
    ("factors: {plant.mass: [1.0]}\n", "'factors.plant.mass'", "unknown parameter"),
    ("grid: {push.force: [0]}\nfactors: {push.force: [1, 2]}\n", "'factors.push.force'", "also set in 'grid.push.force'"),
    ("factors: {command.vx: [0.5]}\n", "'factors.command.vx'", "the 'stand' controller holds still"),
])
def test_bad_config_names_file_key_expected(tmp_path, text, key, expected):
    assert_config_error(_write(tmp_path, text), key, expected)


def assert_config_error(path, key, expected):
    """Loading `path` stops with one line naming the file, the key and what was expected."""
    with pytest.raises(ConfigError) as e:
        load_config(path)
    msg = str(e.value)
    assert str(path) in msg and key in msg and expected in msg, msg
    assert "\n" not in msg
    # named once, not wrapped in pydantic's "Value error" of a nested validation
    assert msg.count(str(path)) == 1 and "Value error" not in msg and "SweepConfig" not in msg, msg


def test_formats_agree(tmp_path):
    y = _write(tmp_path, "seed: 3\nduration: 0.5\ngrid: {push.force: [0, 10]}\n", "a.yaml")
    t = _write(tmp_path, "seed = 3\nduration = 0.5\n[grid]\n\"push.force\" = [0, 10]\n", "a.toml")
    j = _write(tmp_path, json.dumps({"seed": 3, "duration": 0.5, "grid": {"push.force": [0, 10]}}), "a.json")
    cs = [load_config(p) for p in (y, t, j)]
    assert cs[0] == cs[1] == cs[2]
    with pytest.raises(ConfigError, match="unknown config format"):
        load_config(_write(tmp_path, "x", "a.ini"))


def test_unparsable_file_one_line(tmp_path):
    p = _write(tmp_path, "grid: {push.force: [0, 1\nseed: 3\n")
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert str(p) in str(e.value) and "could not be parsed" in str(e.value) and "\n" not in str(e.value)


def test_cli_bad_config_one_line(tmp_path, capsys):
    from hzd_jax.cli import main

    p = _write(tmp_path, "duration: 1.0\nchunk_size: 0\n")
    assert main(["sweep", str(p), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p) in err[0] and "'chunk_size'" in err[0]
    assert not (tmp_path / "run").exists()


def test_samples_grid_times_random_seeded(tmp_path):
    text = ("seed: 7\nfixed: {push.duration: 0.2}\ngrid: {push.force: [0, 50, 100], push.direction: [0, 90]}\n"
            "random: {n: 5, axes: {plant.mass_scale: {dist: uniform, low: 0.9, high: 1.1},"
            " sensing.delay: {dist: randint, low: 0, high: 3}, terrain.kind: {dist: choice, values: [flat, step]},"
            " plant.friction: {dist: normal, mean: 1.0, std: 2.0}}}\n")
    cfg = load_config(_write(tmp_path, text))
    s = sweep.samples(cfg)
    assert len(s) == cfg.n_rollouts() == 30
    # grid point major, random draw minor; the same 5 draws at every grid point
    assert [p["push.force"] for p in s[::5]] == [0, 0, 50, 50, 100, 100]
    assert [p["push.direction"] for p in s[::5]] == [0, 90] * 3
    draws = [[p["plant.mass_scale"] for p in s[i:i + 5]] for i in range(0, 30, 5)]
    assert all(d == draws[0] for d in draws)
    m = np.array(draws[0])
    assert ((m >= 0.9) & (m <= 1.1)).all() and len(set(m)) == 5
    assert {p["sensing.delay"] for p in s} <= {0, 1, 2, 3}
    fr = np.array([p["plant.friction"] for p in s])
    assert ((fr > 0) & (fr <= 5)).all() and len(set(fr[:5])) == 5  # truncated to the allowed range (0, 5]
    assert all(p["push.duration"] == 0.2 for p in s)
    assert sweep.samples(cfg) == s  # reproducible
    other = load_config(_write(tmp_path, text.replace("seed: 7", "seed: 8"), "d.yaml"))
    assert [p["plant.mass_scale"] for p in sweep.samples(other)] != [p["plant.mass_scale"] for p in s]
    # chunks: grouped by scene structure, every rollout exactly once, at most chunk_size each; with
    # chunk_size: auto (the default), a group in equal chunks of at most the automatic length
    for size, auto in ((4, 64), ("auto", 64), ("auto", 7)):
        c2 = cfg.model_copy(update={"chunk_size": size})
        chunks = sweep.plan(c2, s, auto)
        ids = sorted(r for c in chunks for r in c.rollouts)
        assert ids == list(range(30))
        for c in chunks:
            assert {("step" if s[r]["terrain.kind"] == "step" else "plane") for r in c.rollouts} == {c.group}
        for g in {c.group for c in chunks}:
            lens = [len(c.rollouts) for c in chunks if c.group == g]
            if size == "auto":
                n = sum(lens)
                assert len(lens) == -(-n // auto) and max(lens) - min(lens) <= 1, (auto, lens)
            else:
                assert lens == [4] * (len(lens) - 1) + [lens[-1]] and lens[-1] <= 4


def test_joystick_schedules(tmp_path):
    cfg = config.from_dict({"controller": {"kind": "stand"}, "duration": 5.0, "random": {"n": 3},
                            "joystick": {"hold": 2.0, "vx": [0.0, 0.0], "vy": [0.0, 0.0]}})
    js = sweep.joystick(cfg, [0, 1, 2], sweep.samples(cfg))
    assert js.shape == (3, 3, 2) and not js.any()
    with pytest.raises(ConfigError, match="'joystick'.*holds still"):
        config.from_dict({"joystick": {"vx": [0.0, 1.0]}}, "x.yaml")


def test_factors_one_at_a_time(tmp_path):
    text = ("seed: 4\nfixed: {plant.friction: 0.8}\ngrid: {push.force: [0, 50]}\n"
            "factors: {plant.mass_scale: [0.9, 1.1], sensing.delay: [2]}\n"
            "random: {n: 3, axes: {push.direction: {dist: uniform, low: 0, high: 360}}}\n")
    cfg = load_config(_write(tmp_path, text))
    assert cfg.n_cases() == 4 and cfg.n_rollouts() == 2 * 4 * 3
    assert cfg.swept_axes() == ["push.force", "plant.mass_scale", "sensing.delay", "push.direction"]
    assert sweep.cases(cfg) == [("nominal", {}), ("plant.mass_scale", {"plant.mass_scale": 0.9}),
                                ("plant.mass_scale", {"plant.mass_scale": 1.1}), ("sensing.delay", {"sensing.delay": 2})]
    s = sweep.samples(cfg)
    assert len(s) == 24
    # grid point major, then the case, random draw minor; each case changes its factor only
    assert [p["push.force"] for p in s[::12]] == [0, 50]
    assert [p["factor"] for p in s[:12:3]] == ["nominal", "plant.mass_scale", "plant.mass_scale", "sensing.delay"]
    assert [(p["plant.mass_scale"], p["sensing.delay"]) for p in s[:12:3]] == [(1.0, 0), (0.9, 0), (1.1, 0), (1.0, 2)]
    assert all(p["plant.friction"] == 0.8 for p in s)
    assert len({tuple(p["push.direction"] for p in s[i:i + 3]) for i in range(0, 24, 3)}) == 1  # the same draws
    # without factors: no 'factor' key, and the stored config has no 'factors' (old run dirs still resume)
    plain = load_config(SMOKE)
    assert sweep.cases(plain) == [("", {})] and "factor" not in sweep.samples(plain)[0]
    assert "factors" not in config.resolved(plain) and config.resolved(cfg)["factors"]["sensing.delay"] == [2]
    assert config.from_dict(config.resolved(cfg)) == cfg


def test_envelope_of_a_known_table():
    from hzd_jax.lab.report import envelope, factor_rows

    # nominal: 4 rows, all survive; mass 0.8: 1 of 4, 0.9: 4 of 4, 1.1: 3 of 4 (75 %), 1.2: 4 of 4 (beyond a gap)
    f = ["nominal"] * 4 + ["plant.mass_scale"] * 16 + ["push.force"] * 4
    mass = [1.0] * 4 + [0.8] * 4 + [0.9] * 4 + [1.1] * 4 + [1.2] * 4 + [1.0] * 4
    push = [0.0] * 20 + [100.0] * 4
    surv = [1] * 4 + [1, 0, 0, 0] + [1] * 4 + [1, 1, 1, 0] + [1] * 4 + [0] * 4
    n = len(f)
    t = {"rollout": np.arange(n), "factor": np.array(f), "plant.mass_scale": np.array(mass), "push.force": np.array(push),
         "survived": np.array(surv, bool), "cause": np.array(["" if s else "fall" for s in surv]),
         "vel_rmse": np.linspace(0.01, 0.2, n), "tau_peak": np.full(n, 5.0)}
    np.testing.assert_array_equal(factor_rows(t, "push.force"), [True] * 4 + [False] * 16 + [True] * 4)
    env = {e["factor"]: e for e in envelope(t, ["plant.mass_scale", "push.force"])}
    m = env["plant.mass_scale"]
    assert m["base"] == 1.0 and m["tolerated"] == [0.9, 1.0]  # 1.1 falls short, so 1.2 is not reached
    assert [(r["value"], r["rollouts"], r["survival"]) for r in m["values"]] == [
        (0.8, 4, 0.25), (0.9, 4, 1.0), (1.0, 4, 1.0), (1.1, 4, 0.75), (1.2, 4, 1.0)]
    assert m["values"][0]["cause"] == "fall" and m["values"][1]["cause"] == ""
    p = env["push.force"]
    assert p["tolerated"] == [0.0, 0.0] and p["values"][1]["survival"] == 0.0 and p["values"][1]["vel_rmse"] is None
    t["survived"][:4] = False  # the nominal case itself fails: nothing is tolerated
    assert envelope(t, ["plant.mass_scale"])[0]["tolerated"] is None
    # a text factor: the levels that reach the threshold
    kinds = {"rollout": np.arange(6), "factor": np.array(["nominal"] * 2 + ["terrain.kind"] * 4),
             "terrain.kind": np.array(["flat"] * 2 + ["step"] * 2 + ["slope"] * 2), "survived": np.array([1, 1, 1, 0, 1, 1], bool),
             "cause": np.array(["", "", "", "fall", "", ""]), "vel_rmse": np.ones(6), "tau_peak": np.ones(6)}
    (e,) = envelope(kinds, ["terrain.kind"])
    assert e["base"] == "flat" and e["tolerated"] == ["flat", "slope"]
    assert [(r["value"], r["survival"]) for r in e["values"]] == [("flat", 1.0), ("slope", 1.0), ("step", 0.5)]
    from hzd_jax.lab.report import tolerated_text

    assert tolerated_text(e) == "flat, slope" and tolerated_text(m) == "0.9 .. 1" and tolerated_text({"base": 1.0, "tolerated": None}) == "none"
