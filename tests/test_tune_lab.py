"""The tuner on the real lab (slow tier): from a deliberately detuned start (the paper's K_p x 0.3, where the
robot falls within about 2 s) a small run of `hzd tune` on the rollout engine brings validation survival from
0 to at least 3 of 4, by raising K_p. (The estimator's direction and a broken estimator's failure on the same
kind of run are checked on an analytic objective in tests/test_tune.py.)"""

from __future__ import annotations

import json

import pytest
import yaml

TUNE = {
    "name": "tune_recovery",
    "start": "paper",
    "params": {"controller.kp_scale": {"low": 0.1, "high": 3.0, "scale": "log", "start": 0.3}},
    "perturbations": {"fixed": {"terrain.kind": "flat"},
                      "random": {"n": 1, "axes": {"plant.mass_scale": {"dist": "uniform", "low": 0.95, "high": 1.05}}},
                      "commands": [[0.3, 0.0], [0.0, 0.0]]},
    "objective": {"time_frac": 1.0},
    "optimizer": {"name": "adam", "learning_rate": 0.6, "options": {"b1": 0.5}, "pairs": 2, "perturbations": 2,
                  "iterations": 5, "horizon": 2.5, "sigma": 0.4, "seed": 3},
    "validation": {"n": 4, "seed": 103, "every": 5},
}


@pytest.mark.slow
def test_tuner_recovers_a_detuned_kp_on_the_engine(tmp_path, capsys):
    from hzd_jax.cli import main

    cfg = tmp_path / "tune.yaml"
    cfg.write_text(yaml.safe_dump(TUNE))
    out = tmp_path / "run"
    assert main(["tune", str(cfg), "--out", str(out), "--json", "--no-progress"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["start_validation"]["survival"] == 0.0  # K_p x 0.3: every validation robot falls
    assert s["best_validation"]["survival"] >= 0.75
    assert s["best_params"]["controller.kp_scale"] > 0.6
    best = json.loads((out / "best_params.json").read_text())
    assert best["params"]["controller.kp_scale"] == pytest.approx(s["best_params"]["controller.kp_scale"])
