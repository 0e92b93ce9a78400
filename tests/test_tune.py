"""hzd_jax.tune: the ES estimator on an analytic objective, the tuner on an analytic fake lab
(recovery from a detuned start, and the same check failing for broken estimators), bounds, resume
after kill -9, config errors. CPU, seconds."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from hzd_jax.lab.config import ConfigError
from hzd_jax.tune import TuneError, es, load_config, tune
from hzd_jax.tune import tuner as tuner_mod
from hzd_jax.tune.config import from_dict
from hzd_jax.tune.params import ParamSpace
from hzd_jax.tune.tuner import read_log

ROOT = Path(__file__).resolve().parents[1]

# ------------------------------------------------------------------ the analytic fake lab
#: Three parameters as the lab names them, with bounds and scales.
PARAMS = {"controller.kp_scale": (0.3, 3.0, "log"), "controller.kd_scale": (0.2, 5.0, "log"),
          "controller.fp_kd[y]": (0.05, 0.5, "linear")}
#: The hidden optimum, as positions s in [0, 1] of the scaled interval; and the detuned start.
S_OPT = {"controller.kp_scale": 0.7, "controller.kd_scale": 0.6, "controller.fp_kd[y]": 0.4}
S_START = {"controller.kp_scale": 0.15, "controller.kd_scale": 0.1, "controller.fp_kd[y]": 0.9}
WIDTH = 0.25  # distance unit of the fake's survival logit, in scaled units


def scaled(name, x):
    lo, hi, sc = PARAMS[name]
    x = np.asarray(x, np.float64)
    return (np.log(x / lo) / np.log(hi / lo)) if sc == "log" else (x - lo) / (hi - lo)


def natural(name, s):
    lo, hi, sc = PARAMS[name]
    return float(lo * (hi / lo) ** s) if sc == "log" else lo + s * (hi - lo)


def distance(cands) -> np.ndarray:
    """(C,) distance of candidates from the hidden optimum, in units of WIDTH of the scaled space."""
    return np.sqrt(sum((scaled(n, v) - S_OPT[n]) ** 2 for n, v in cands.items())) / WIDTH


def fake_evaluate(candidates, *, seed, n_perturbations, horizon, chaos=0.3):
    """A robot that survives draw k with probability sigmoid(4 (1.2 - distance) - b_k + noise):
    b_k ~ N(0, 0.5) the draw's difficulty and u_k ~ U(0, 1) its luck, both from `seed` (common random
    numbers); noise ~ N(0, chaos) per (candidate, draw) from a hash of the candidate and the seed (the
    chaotic part of a rollout). time_frac = min(1, p / u_k); vel_rmse grows with the distance."""
    for n, v in candidates.items():
        lo, hi, _ = PARAMS[n]
        assert np.all((v >= lo) & (v <= hi)), (n, v)
    d = distance(candidates)
    rng = np.random.default_rng(seed)
    b = rng.normal(0.0, 0.5, n_perturbations)
    u = rng.uniform(size=n_perturbations)
    noise = np.empty((len(d), n_perturbations))
    for c in range(len(d)):
        key = np.array([candidates[n][c] for n in sorted(candidates)]).tobytes() + str(seed).encode()
        noise[c] = np.random.default_rng(int.from_bytes(hashlib.sha256(key).digest()[:8], "little")).normal(
            0.0, chaos, n_perturbations)
    p = 1.0 / (1.0 + np.exp(-(4.0 * (1.2 - d[:, None]) - b[None] + noise)))
    zero = np.zeros_like(p)
    return {"survived": u[None] < p, "time_frac": np.minimum(1.0, p / u[None]),
            "vel_rmse": zero + 0.02 + 0.1 * d[:, None], "torque_rms": zero + 10.0, "cot": zero + 0.5}


def fake_config(**over) -> dict:
    """A tune config of the three parameters from the detuned start (20 iterations of 8 pairs x 8 draws)."""
    cfg = {"name": "fake",
           "params": {n: {"low": lo, "high": hi, "scale": sc, "start": natural(n, S_START[n])}
                      for n, (lo, hi, sc) in PARAMS.items()},
           "objective": {"time_frac": 1.0, "vel_rmse": 1.0},
           "optimizer": {"name": "adam", "options": {"b1": 0.5}, "learning_rate": 0.5,
                         "schedule": {"kind": "cosine"}, "pairs": 8, "perturbations": 8, "iterations": 20,
                         "horizon": 2.0, "sigma": 0.3, "seed": 0},
           "validation": {"n": 64, "seed": 1000, "every": 5}}
    for k, v in over.items():
        sec, _, key = k.partition("__")
        if key:
            cfg[sec] = {**cfg[sec], key: v}
        else:
            cfg[sec] = v
    return cfg


# ------------------------------------------------------------------ ES estimator
def test_es_gradient_points_along_the_true_gradient_of_a_quadratic():
    """F(z) = -(z - z*)' A (z - z*) in 4-D, sigma 0.1 at distance ~0.7: with 128 antithetic pairs the
    centred-rank estimate has cosine > 0.9 with the true loss gradient 2 A (z - z*) for each of 50 noise
    seeds (measured: min 0.935 over 200 seeds; 64 pairs: mean 0.978, min 0.879)."""
    A = np.diag([1.0, 2.0, 0.5, 3.0])
    z_opt = np.array([0.3, -0.4, 0.5, 0.2])
    z = np.zeros(4)
    true = 2.0 * A @ (z - z_opt)
    cos, raw = [], []
    for seed in range(50):
        eps = es.noise(seed, 3, 128, 4)
        zs = es.population(z, eps, 0.1)
        f = -np.einsum("ci,ij,cj->c", zs - z_opt, A, zs - z_opt)
        g = es.loss_gradient(eps, f[:128], f[128:256], 0.1)
        cos.append(g @ true / np.linalg.norm(g) / np.linalg.norm(true))
        raw.append(es.loss_gradient(eps, f[:128], f[128:256], 0.1, shaping="none"))
    assert min(cos) > 0.9, min(cos)
    # without shaping the estimate is unbiased: (1/n) sum eps eps' grad, mean over 50 x 128 draws
    np.testing.assert_allclose(np.mean(raw, axis=0), true, rtol=0, atol=0.1 * np.linalg.norm(true))


def test_centred_ranks_and_common_structure():
    r = es.centred_ranks(np.array([3.0, 1.0, 2.0, 2.0]))
    np.testing.assert_allclose(r, [0.5, -0.5, 0.0, 0.0])  # ties share their mean rank
    # equal fitness within every pair (e.g. all survive): no gradient
    eps = es.noise(0, 0, 5, 3)
    assert np.all(es.loss_gradient(eps, np.ones(5), np.ones(5), 0.2) == 0)
    # the noise and the training seeds are pure functions of (seed, iteration)
    np.testing.assert_array_equal(es.noise(7, 4, 5, 3), es.noise(7, 4, 5, 3))
    assert not np.array_equal(es.noise(7, 4, 5, 3), es.noise(7, 5, 5, 3))
    assert es.train_seed(7, 4) == es.train_seed(7, 4) != es.train_seed(7, 5)


# ------------------------------------------------------------------ the bounded parameterization
def test_parameterization_maps_onto_the_bounds():
    space = ParamSpace.from_config(from_dict(fake_config()))
    x = np.array([[natural(n, s) for n, s in S_START.items()], [natural(n, s) for n, s in S_OPT.items()]])
    np.testing.assert_allclose(space.to_natural(space.to_z(x)), x, rtol=1e-12)
    # the scaled position is sigmoid(z): linear or log
    z = space.to_z(x)
    np.testing.assert_allclose(1 / (1 + np.exp(-z[0])), list(S_START.values()), rtol=1e-12)
    ext = space.to_natural(np.array([[-1e6] * 3, [1e6] * 3, [-40.0] * 3, [40.0] * 3]))
    np.testing.assert_array_equal(ext[0], space.low)
    np.testing.assert_array_equal(ext[1], space.high)
    assert np.all(ext >= space.low) and np.all(ext <= space.high)
    zz = np.linspace(-50, 50, 2001)[:, None].repeat(3, 1)
    xs = space.to_natural(zz)
    assert np.all(xs >= space.low) and np.all(xs <= space.high)
    assert np.all(np.diff(xs, axis=0) >= -4e-16 * xs[1:])  # monotone up to the last ulp
    with pytest.raises(ValueError, match="controller.kp_scale"):
        space.to_z(np.array([3.0, 1.0, 0.2]))  # at the bound: no finite z


# ------------------------------------------------------------------ the tuner
def recovered(r) -> bool:
    """The recovery criterion: the final parameters within 0.25 WIDTH of the hidden optimum (0.06 of each
    scaled interval) and validation survival up by at least 0.6 from the start."""
    d = distance({n: np.array([v]) for n, v in r.final_params.items()})[0]
    return bool(d < 0.25 and r.best_validation["survival"] - r.start_validation["survival"] >= 0.6)


def test_tuner_recovers_from_a_detuned_start(tmp_path):
    """From the detuned start (survival 0 % on the 64 validation draws) 20 iterations of 8 pairs x 8 draws
    reach the hidden optimum (measured: distance 0.04 WIDTH, validation survival 100 %; the sign-flipped
    and random estimators of the next test end at 4.4 and 3.1 WIDTH with 0 %)."""
    r = tune(from_dict(fake_config()), fake_evaluate, tmp_path / "t", progress=False)
    assert r.start_validation["survival"] == 0.0
    assert recovered(r), (r.final_params, r.best_validation)
    log = read_log(tmp_path / "t" / "log.parquet")
    assert list(log["iteration"]) == list(range(21))
    assert np.isnan(log["val_survival"]).tolist() == [i % 5 != 0 for i in range(21)]
    assert r.best_iteration in (0, 5, 10, 15, 20)
    assert r.rollouts == 20 * 17 * 8 + 5 * 64
    # best_params.json is a parameter file that `start:` accepts, with the best validated parameters
    best = json.loads((tmp_path / "t" / "best_params.json").read_text())
    assert best["preset_of"] == "paper" and best["meta"]["iteration"] == r.best_iteration
    assert best["params"] == pytest.approx(r.best_params)
    cfg2 = fake_config(start=str(tmp_path / "t" / "best_params.json"))
    for p in cfg2["params"].values():
        p.pop("start")
    from hzd_jax.tune.config import start_values

    assert start_values(from_dict(cfg2))[0] == pytest.approx(r.best_params)
    for f in ("report.html", "learning_curves.png", "params.png", "config.yaml", "checkpoint.npz"):
        assert (tmp_path / "t" / f).stat().st_size > 0


@pytest.mark.parametrize("broken", ["sign_flipped", "random"])
def test_broken_estimator_fails_the_recovery_check(tmp_path, monkeypatch, broken):
    """The same run with the estimate's sign flipped, or replaced by a random vector of the same norm,
    fails `recovered` (it stays at 0 % / drifts): the recovery test can fail for the right reason."""
    true = es.loss_gradient
    rng = np.random.default_rng(5)

    def fake(eps, fp, fm, sigma, shaping="centred_rank"):
        g = true(eps, fp, fm, sigma, shaping)
        if broken == "sign_flipped":
            return -g
        v = rng.standard_normal(g.shape)
        return v / np.linalg.norm(v) * np.linalg.norm(g)

    monkeypatch.setattr(tuner_mod.es, "loss_gradient", fake)
    r = tune(from_dict(fake_config()), fake_evaluate, tmp_path / "t", progress=False)
    assert not recovered(r), (r.final_params, r.best_validation)


def test_iterates_stay_inside_the_bounds_with_a_huge_learning_rate(tmp_path):
    """sgd with learning rate 1e6: z runs off to +-1e5 and beyond, the natural values sit at the bounds
    (fake_evaluate asserts every candidate is inside [low, high])."""
    cfg = from_dict(fake_config(optimizer__name="sgd", optimizer__options={}, optimizer__learning_rate=1e6,
                                optimizer__iterations=6))
    tune(cfg, fake_evaluate, tmp_path / "t", progress=False)
    log = read_log(tmp_path / "t" / "log.parquet")
    for n, (lo, hi, _) in PARAMS.items():
        v = log[f"param.{n}"]
        assert np.all((v >= lo) & (v <= hi)), (n, v)
        assert np.any((v == lo) | (v == hi))  # it did hit a bound: the test is not vacuous


def test_fitness_weights_and_evaluate_checks():
    cfg = from_dict(fake_config(objective={"time_frac": 2.0, "survived": 1.0, "vel_rmse": 3.0, "torque_rms": 0.5,
                                           "cot": 4.0}))
    m = {"time_frac": np.array([[1.0, 0.5]]), "survived": np.array([[1.0, 0.0]]), "vel_rmse": np.array([[0.1, 0.3]]),
         "torque_rms": np.array([[2.0, 4.0]]), "cot": np.array([[0.5, 0.25]])}
    want = np.mean([2 * 1.0 + 1 - 3 * 0.1 - 0.5 * 2 - 4 * 0.5, 2 * 0.5 + 0 - 3 * 0.3 - 0.5 * 4 - 4 * 0.25])
    assert tuner_mod.fitness(m, cfg.objective)[0] == pytest.approx(want)
    with pytest.raises(TuneError, match=r"'cot' of shape \(1, 3\)"):
        tuner_mod.check_metrics({**m, "cot": np.zeros((1, 3))}, 1, 2, cfg.objective)
    with pytest.raises(TuneError, match="non-finite 'vel_rmse'"):
        tuner_mod.check_metrics({**m, "vel_rmse": np.array([[np.nan, 0.1]])}, 1, 2, cfg.objective)
    with pytest.raises(TuneError, match="no 'torque_rms'"):
        tuner_mod.check_metrics({k: v for k, v in m.items() if k != "torque_rms"}, 1, 2, cfg.objective)


# ------------------------------------------------------------------ resume
_VOLATILE = ("seconds", "rollouts_per_s")  # wall-clock columns


def _state(d: Path) -> tuple[dict, dict]:
    log = {k: v for k, v in read_log(d / "log.parquet").items() if k not in _VOLATILE}
    with np.load(d / "checkpoint.npz") as z:
        ck = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    meta.pop("elapsed_s")
    for r in meta["rows"]:
        for k in _VOLATILE:
            r.pop(k)
    ck["meta"] = meta
    return log, ck


_KILLER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {root!r})
    from tests.test_tune import fake_evaluate
    from hzd_jax.tune import load_config, tune
    calls = [0]
    def evaluate(candidates, **kw):
        calls[0] += 1
        if calls[0] == {kill_at}:
            os.kill(os.getpid(), signal.SIGKILL)
        return fake_evaluate(candidates, **kw)
    tune(load_config({cfg!r}), evaluate, {out!r}, resume=True, progress=False)
""")


def test_resume_after_kill_9_repeats_the_uninterrupted_run(tmp_path):
    """Kill -9 in a training evaluate (call 4 = iteration 2), resume and kill again in a validation
    evaluate (call 5 of the second process = the validation of iteration 5), roll the log back by one row
    (a kill between checkpoint and log) and leave a half-written temp file, resume to the end: log.parquet and checkpoint.npz equal those
    of an uninterrupted run exactly (all but the wall-clock columns)."""
    cfg_file = tmp_path / "tune.yaml"
    cfg_file.write_text(yaml.safe_dump(fake_config(optimizer__iterations=8, validation__every=5)))
    tune(load_config(cfg_file), fake_evaluate, tmp_path / "ref", progress=False)
    out = tmp_path / "run"
    for kill_at, done in ((4, 2), (5, 5)):
        code = _KILLER.format(root=str(ROOT), kill_at=kill_at, cfg=str(cfg_file), out=str(out))
        p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert p.returncode == -9, p.stderr[-2000:]
        with np.load(out / "checkpoint.npz") as z:
            assert json.loads(str(z["meta"]))["iteration"] == done  # at most the iteration in flight lost
    rows = json.loads(str(np.load(out / "checkpoint.npz")["meta"]))["rows"]
    tuner_mod.write_log(out / "log.parquet", rows[:-1])
    (out / ".checkpoint.npz.12345.part").write_bytes(b"half a checkpoint")  # a kill inside a write
    calls = []

    def counting(candidates, **kw):
        calls.append(kw["seed"])
        return fake_evaluate(candidates, **kw)

    r = tune(load_config(cfg_file), counting, out, resume=True, progress=False)
    assert r.iterations == 8
    # it continued from the checkpoint: iteration 5 (training + validation), 6, 7, the final validation
    assert calls == [es.train_seed(0, 5), 1000, es.train_seed(0, 6), es.train_seed(0, 7), 1000]
    ref_log, ref_ck = _state(tmp_path / "ref")
    got_log, got_ck = _state(out)
    assert ref_log.keys() == got_log.keys()
    for k in ref_log:
        np.testing.assert_array_equal(got_log[k], ref_log[k], err_msg=k)
    assert ref_ck.keys() == got_ck.keys()
    for k in ref_ck:
        if k == "meta":
            assert got_ck[k] == ref_ck[k]
        else:
            np.testing.assert_array_equal(got_ck[k], ref_ck[k], err_msg=k)
    assert not list(out.glob(".*.part"))
    # a finished run resumes to the same result without evaluating anything
    r2 = tune(load_config(cfg_file), lambda *a, **k: pytest.fail("evaluated"), out, resume=True, progress=False)
    assert r2.best_params == r.best_params


def test_resume_with_a_changed_config_is_refused(tmp_path):
    out = tmp_path / "t"
    tune(from_dict(fake_config(optimizer__iterations=2)), fake_evaluate, out, progress=False)
    with pytest.raises(TuneError, match="not empty; pass --resume"):
        tune(from_dict(fake_config(optimizer__iterations=2)), fake_evaluate, out, progress=False)
    with pytest.raises(TuneError) as e:
        tune(from_dict(fake_config(optimizer__iterations=2, optimizer__learning_rate=0.2)), fake_evaluate, out,
             resume=True, progress=False, config_path="configs/x.yaml")
    msg = str(e.value)
    assert "\n" not in msg and "optimizer.learning_rate" in msg and "resume needs the same config" in msg
    # a changed start value counts too (it is part of the resolved config)
    cfg = fake_config(optimizer__iterations=2)
    cfg["params"]["controller.kp_scale"]["start"] = 0.5
    with pytest.raises(TuneError, match="resolved.start_values.controller.kp_scale"):
        tune(from_dict(cfg), fake_evaluate, out, resume=True, progress=False)


def test_run_tune_command_prints_a_json_summary(tmp_path, capsys):
    from hzd_jax.commands.tune import run_tune_command

    cfg_file = tmp_path / "tune.yaml"
    cfg_file.write_text(yaml.safe_dump(fake_config(optimizer__iterations=3)))
    assert run_tune_command(cfg_file, tmp_path / "t", resume=False, json_out=True, evaluate=fake_evaluate,
                            progress=False) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["iterations"] == 3 and set(s["best_params"]) == set(PARAMS)
    assert Path(s["files"]["best_params"]).exists()


# ------------------------------------------------------------------ config errors
@pytest.mark.parametrize("name", ["tune_robust_cpu.yaml", "tune_robust.yaml", "tune_robust_cpu_stage3.yaml",
                                  "tune_robust_cpu_stage3_joystick.yaml"])
def test_example_configs_load_and_name_lab_parameters(name):
    """The shipped tune configs load, and the lab's evaluator accepts their parameters and perturbations
    (names checked against the walking controller's axes; draws made as sweep samples)."""
    from hzd_jax.tune.lab_eval import LabEvaluator

    cfg = load_config(ROOT / "configs" / name)
    assert "controller.kp_scale" in cfg.params and "controller.kd_scale" in cfg.params
    ev = LabEvaluator(cfg, name)
    start = {k: 1.0 if k.endswith("_scale") else 0.1 for k in cfg.params}
    sweep_cfg, draws = ev.draws(cfg.optimizer.seed, 6, cfg.optimizer.horizon, start)
    assert len(draws) == 6 and len({d["plant.mass_scale"] for d in draws}) == 6  # fresh random draws
    assert sweep_cfg.duration == cfg.optimizer.horizon
    again = ev.draws(cfg.optimizer.seed, 6, cfg.optimizer.horizon, start)[1]
    assert again == draws  # the draws depend on the seed alone


def test_lab_evaluator_refuses_a_perturbed_tuned_parameter(tmp_path):
    from hzd_jax.tune.lab_eval import LabEvaluator

    cfg = yaml.safe_load((ROOT / "configs" / "tune_robust_cpu.yaml").read_text())
    cfg["params"]["plant.mass_scale"] = {"low": 0.5, "high": 1.5, "scale": "linear", "start": 1.0}
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match=r"params.plant.mass_scale.*also drawn by the perturbations"):
        LabEvaluator(load_config(p), str(p))
    cfg["params"].pop("plant.mass_scale")
    cfg["params"]["controller.kp[nose]"] = {"low": 1, "high": 2, "scale": "linear", "start": 1.5}
    p.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match=r"unknown element 'nose'"):
        LabEvaluator(load_config(p), str(p))


def _bad(tmp_path, cfg: dict, name="tune_x.yaml") -> str:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(p)), msg
    return msg


def _with_param(**kw) -> dict:
    cfg = fake_config()
    cfg["params"] = {**cfg["params"], "controller.kd[pelvis_roll]": kw}
    return cfg


@pytest.mark.parametrize("cfg, key, text", [
    (_with_param(low=-1, high=2, scale="log"), "params.controller.kd[pelvis_roll].low", "expected a number > 0"),
    (_with_param(low=2, high=1, scale="linear"), "params.controller.kd[pelvis_roll].high", "expected a number > low"),
    (_with_param(low=1, high=2, scale="log", start=3), "params.controller.kd[pelvis_roll].start", "strictly inside"),
    (_with_param(low=1, high=2, scale="cubic"), "params.controller.kd[pelvis_roll].scale", "'log' or 'linear'"),
    (_with_param(low=1, high=2), "params.controller.kd[pelvis_roll].scale", "Field required"),
    (_with_param(low=1, high=2, scale="log", step=3), "params.controller.kd[pelvis_roll].step",
     "unknown key; expected one of ['high', 'low', 'scale', 'start']"),
    (fake_config(validation__seed=0), "validation.seed", "held out from training"),
    (fake_config(optimizer__name="adamm"), "optimizer.name", "expected one of"),
    (fake_config(optimizer__options={"momentumm": 0.9}), "optimizer.options", "does not accept"),
    (fake_config(optimizer__pairs=0), "optimizer.pairs", "greater than or equal to 1"),
    (fake_config(optimizer__schedule={"kind": "exponential"}), "optimizer.schedule.decay_rate", "Field required"),
    (fake_config(optimizer__schedule={"kind": "cosine", "alpha": 2}), "optimizer.schedule.alpha", "less than or equal"),
    (fake_config(optimizer__schedule={"kind": "cosine", "beta": 2}), "optimizer.schedule.beta",
     "unknown key; expected one of ['alpha', 'kind']"),
    (fake_config(objective={"time_frac": 0.0}), "objective", "at least one weight > 0"),
    (fake_config(objective={"survival": 1.0}), "objective.survival", "unknown key"),
    (fake_config(perturbations={"sweep": "no/such.yaml"}), "perturbations.sweep", "file not found"),
    (fake_config(perturbations={"sweep": "configs/walk_robustness_cpu.yaml", "grid": {"push.force": [0]}}),
     "perturbations.grid", "either sweep or inline"),
    (fake_config(perturbations={"commands": [[0.0, 0.1, 0.2]]}), "perturbations.commands[0]", "at most 2"),
    (fake_config(perturbations={"sweep": "configs/walk_robustness_cpu.yaml", "joystick": {"hold": 1.0}}),
     "perturbations.joystick", "either sweep or inline"),
    (fake_config(perturbations={"commands": [[0.0, 0.1]], "joystick": {"hold": 1.0}}), "perturbations.joystick",
     "either commands or joystick"),
    (fake_config(start="no_such_params.json"), "start", "parameter file not found"),
    (fake_config(validation__every=0), "validation.every", "greater than or equal to 1"),
    ({**fake_config(), "iterations": 3}, "iterations", "unknown key; expected one of"),
])
def test_bad_configs_give_one_line_errors_naming_file_and_key(tmp_path, cfg, key, text):
    msg = _bad(tmp_path, cfg)
    assert f"key '{key}'" in msg and text in msg, msg


def test_bad_start_files_and_presets(tmp_path):
    pf = tmp_path / "start.json"
    pf.write_text(json.dumps({"preset_of": "paper", "params": {"controller.kp_scale": "high"}}))
    msg = _bad(tmp_path, fake_config(start=str(pf)))
    assert "key 'start'" in msg and "params.controller.kp_scale" in msg
    pf.write_text("{not json")
    assert "could not be parsed" in _bad(tmp_path, fake_config(start=str(pf)))
    from hzd_jax.tune.config import start_values

    cfg = fake_config(start="stiff")
    with pytest.raises(ConfigError, match="key 'start': unknown preset 'stiff'"):
        start_values(from_dict(cfg), where="t.yaml")
    cfg = fake_config()
    cfg["params"]["controller.fp_kd[y]"].pop("start")
    with pytest.raises(ConfigError, match=r"key 'params.controller.fp_kd\[y\].start': preset 'paper' gives no value"):
        start_values(from_dict(cfg), where="t.yaml")
    # the lab's presets (a callable) supply it; a value outside the bounds names where it came from
    assert start_values(from_dict(cfg), presets=lambda name: {"controller.fp_kd[y]": 0.2})[0]["controller.fp_kd[y]"] == 0.2
    with pytest.raises(ConfigError, match="start value of 'controller.fp_kd.y.' must lie strictly inside"):
        start_values(from_dict(cfg), presets=lambda name: {"controller.fp_kd[y]": 0.6})


# ------------------------------------------------------------------ start preset, start file, envelope
def test_a_parameter_file_applies_its_preset_first(tmp_path):
    """best_params.json's preset_of holds for the values it does not list (hzd sweep/walk --params)."""
    from hzd_jax.control.controller import PRESETS
    from hzd_jax.lab.controller import read_params_file

    p = tmp_path / "best.json"
    p.write_text(json.dumps({"preset_of": "robust_cpu", "params": {"controller.fp_kp[y]": 0.2}}))
    assert read_params_file(p) == {**PRESETS["robust_cpu"], "controller.fp_kp[y]": 0.2}
    p.write_text(json.dumps({"params": {"controller.kd_scale": 2.0}}))
    assert read_params_file(p) == {"controller.kd_scale": 2.0}  # no preset_of: the paper's
    p.write_text(json.dumps({"preset_of": "stiff", "params": {}}))
    with pytest.raises(ConfigError, match=r"best.json: key 'preset_of': unknown preset 'stiff'"):
        read_params_file(p)


def test_lab_evaluator_applies_the_start_preset_and_start_file(tmp_path):
    """Every candidate is evaluated on the start's preset and the start file's untuned values."""
    from hzd_jax.tune.lab_eval import LabEvaluator

    cfg = yaml.safe_load((ROOT / "configs" / "tune_robust_cpu.yaml").read_text())
    tuned = {k: 1.0 if k.endswith("_scale") else 0.1 for k in cfg["params"]}
    cfg["start"] = "robust_cpu"
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg))
    sweep_cfg = LabEvaluator(load_config(p), str(p))._cfg(1, 4, 2.0, tuned)
    assert sweep_cfg.controller.preset == "paper"  # the preset's untuned values are fixed values on the paper's
    assert sweep_cfg.fixed["controller.kp_scale"] == 1.0  # tuned: the candidate's, not the preset's 1.468
    start = tmp_path / "start.json"
    start.write_text(json.dumps({"preset_of": "paper", "params": {"controller.fp_limit[y]": 0.2}}))
    cfg["start"] = str(start)
    for k in cfg["params"]:
        cfg["params"][k]["start"] = (cfg["params"][k]["low"] + cfg["params"][k]["high"]) / 2
    p.write_text(yaml.safe_dump(cfg))
    sweep_cfg = LabEvaluator(load_config(p), str(p))._cfg(1, 4, 2.0, tuned)
    assert sweep_cfg.controller.preset == "paper"
    assert sweep_cfg.fixed["controller.fp_limit[y]"] == 0.2 and sweep_cfg.fixed["controller.kp_scale"] == 1.0


def test_best_params_file_walks_the_evaluated_parameters(tmp_path):
    """From a preset with its own scales (robust: K_p x 1.468, the torque-scale estimate on): a tuned kp_scale
    starts at the preset's, replaces it in the evaluation (not multiplies), and the parameter file written for
    that candidate gives the controller the same Params, every field, as the evaluated rollout."""
    from hzd_jax.control.controller import PRESETS, Params
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.lab.axes import apply_axes
    from hzd_jax.lab.config import controller_schema
    from hzd_jax.lab.controller import walking_params
    from hzd_jax.model import assets
    from hzd_jax.tune.config import start_values
    from hzd_jax.tune.lab_eval import LabEvaluator, lab_presets
    from hzd_jax.tune.tuner import _param_file

    cfg = yaml.safe_load((ROOT / "configs" / "tune_robust_cpu.yaml").read_text())
    cfg["start"] = "robust"
    cfg["params"] = {"controller.kp_scale": cfg["params"]["controller.kp_scale"],
                     "controller.ff_adapt_gain": {"low": 0.5, "high": 16.0, "scale": "log"}}
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg))
    tc = load_config(p)
    start, base, file_params = start_values(tc, lab_presets(), str(p))
    assert start == {"controller.kp_scale": PRESETS["robust"]["controller.kp_scale"], "controller.ff_adapt_gain": 4.0}
    cand = {"controller.kp_scale": 2.0, "controller.ff_adapt_gain": 6.0}
    sweep_cfg = LabEvaluator(tc, str(p))._cfg(1, 4, 2.0, cand)
    schema = controller_schema("walking")
    paper = Params.default(NominalModel.from_mjmodel(assets.load_model("flat")))
    axes = {k: [v] for k, v in sweep_cfg.fixed.items() if k.startswith("controller.")}
    evaluated = apply_axes(walking_params(sweep_cfg.controller, paper), schema, axes, 1)
    f = tmp_path / "best.json"
    f.write_text(json.dumps(_param_file(SimpleNamespace(names=list(cand)), np.array(list(cand.values())), base,
                                        file_params, {})))
    walked = walking_params(sweep_cfg.controller.model_copy(update={"params_file": str(f)}), paper)
    for name in Params.__dataclass_fields__:
        np.testing.assert_array_equal(np.asarray(getattr(evaluated, name))[0], np.asarray(getattr(walked, name)),
                                      err_msg=name)
    np.testing.assert_allclose(np.asarray(walked.kp), 2.0 * np.asarray(paper.kp), rtol=1e-6)
    assert float(walked.ff_adapt_gain) == 6.0  # the candidate's; the preset's untuned values kept:
    assert float(walked.command_rate[1]) == np.float32(PRESETS["robust"]["controller.command_rate[y]"])


def _fake_run(d: Path, survived_at: dict) -> Path:
    """A one-factor-at-a-time run directory (mass 0.8 .. 1.2, 4 rollouts per value) whose survival per value is
    survived_at[value] (share)."""
    from hzd_jax.lab.sweep import table_path, write_table

    vals = [1.0, 0.8, 0.9, 1.1, 1.2]
    rows = [(v, i < round(4 * survived_at[v])) for v in vals for i in range(4)]
    n = len(rows)
    t = {"rollout": np.arange(n), "factor": np.array(["nominal" if v == 1.0 else "plant.mass_scale" for v, _ in rows]),
         "plant.mass_scale": np.array([v for v, _ in rows]), "command.vx": np.zeros(n),
         "survived": np.array([s for _, s in rows]), "cause": np.array(["" if s else "pelvis_low" for _, s in rows]),
         "vel_rmse": np.full(n, 0.05), "tau_peak": np.full(n, 50.0), "t_survived": np.full(n, 10.0)}
    d.mkdir(parents=True)
    write_table(table_path(d / "results"), t)
    return d


def test_run_tune_command_adds_the_start_vs_best_envelope(tmp_path, capsys):
    """With `envelope`, the summary and the report hold the start against the best per factor."""
    from hzd_jax.commands.tune import run_tune_command
    from hzd_jax.lab.compare import compare_runs

    cfg = fake_config(optimizer__iterations=2)
    cfg["envelope"] = {"sweep": "configs/walk_envelope_cpu.yaml"}
    cfg_file = tmp_path / "tune.yaml"
    cfg_file.write_text(yaml.safe_dump(cfg))
    calls = []

    def envelope(c, out_dir, start_params):  # the lab's run_envelope, with made-up sweep results
        calls.append(dict(start_params))
        env = Path(out_dir) / "envelope"
        a = _fake_run(env / "start", {1.0: 1.0, 0.8: 0.25, 0.9: 0.5, 1.1: 1.0, 1.2: 0.5})
        b = _fake_run(env / "best", {1.0: 1.0, 0.8: 0.75, 0.9: 1.0, 1.1: 1.0, 1.2: 1.0})
        return compare_runs([a, b], names=["start", "best"], out=env)

    assert run_tune_command(cfg_file, tmp_path / "t", resume=False, json_out=True, evaluate=fake_evaluate,
                            progress=False, envelope=envelope) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert calls and set(calls[0]) == set(PARAMS)
    assert s["envelope"]["survival"] == {"start": 0.65, "best": 0.95}
    assert s["envelope"]["tolerated"]["plant.mass_scale"] == {"start": [1.0, 1.1], "best": [0.9, 1.2]}
    page = (tmp_path / "t" / "report.html").read_text()
    assert "Start vs best on the envelope" in page and "1 .. 1.1" in page and "0.9 .. 1.2" in page
    assert "0.8: 25% / 75%" in page


@pytest.mark.parametrize("sweep, text", [
    ("no/such.yaml", "file not found"),
    ("configs/walk_robustness_cpu.yaml", "expected a sweep config with a 'factors' section"),
    ("configs/stand_robustness.yaml", "expected a sweep config with a 'factors' section|expected controller.kind 'walking'"),
])
def test_bad_envelope_sweeps(tmp_path, sweep, text):
    msg = _bad(tmp_path, {**fake_config(), "envelope": {"sweep": sweep}})
    assert "key 'envelope.sweep'" in msg and __import__("re").search(text, msg), msg


def test_joystick_draws_are_common_to_every_candidate(tmp_path):
    """perturbations.joystick: every candidate's copy of a draw walks the same random command schedule (common
    random numbers), distinct draws walk distinct ones, and each schedule stays in the joystick's box."""
    from hzd_jax.lab import sweep as lab_sweep
    from hzd_jax.tune.lab_eval import LabEvaluator

    cfg = yaml.safe_load((ROOT / "configs" / "tune_robust_cpu.yaml").read_text())
    cfg["perturbations"]["grid"] = {}
    cfg["perturbations"]["joystick"] = {"hold": 1.0, "vx": [-0.3, 0.6], "vy": [-0.2, 0.2]}
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(cfg))
    ev = LabEvaluator(load_config(p), str(p))
    P, names = 5, list(cfg["params"])
    sweep_cfg, draws = ev.draws(3, P, 3.0, {k: 1.0 for k in names})
    cands = {k: np.array([1.0, 1.5, 0.7]) if k.endswith("_scale") else np.array([0.1, 0.2, 0.3]) for k in names}
    samples = ev.samples(draws, cands)
    sched = lab_sweep.joystick(sweep_cfg, list(range(len(samples))), samples).reshape(3, P, -1, 2)
    assert sched.shape[2] == 3  # three 1-s segments over the 3-s horizon
    for c in (1, 2):
        np.testing.assert_array_equal(sched[c], sched[0])
    assert len({sched[0, i].tobytes() for i in range(P)}) == P
    assert np.all((sched[..., 0] >= -0.3) & (sched[..., 0] <= 0.6) & (np.abs(sched[..., 1]) <= 0.2))
    cfg["perturbations"]["grid"] = {"command.vx": [0.0, 0.3]}  # a constant command and a joystick: refused
    p.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match="joystick"):
        LabEvaluator(load_config(p), str(p)).draws(3, P, 3.0, {k: 1.0 for k in names})
