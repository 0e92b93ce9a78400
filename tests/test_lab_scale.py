"""Scaling a sweep: the batch split over several devices, chunks run on Ray workers (also the tuner's
evaluation), and other chunk sizes give the same rollouts (a tiny standing sweep: 8 robots x 0.2 s, random plant, noise and push).

The reference runs on one device in chunks of 2 (batched calls 2 wide). Float rounding on a CPU
depends on a call's width, so the exact comparisons keep 2 robots per device: 4 forced host devices
x 2 (chunk_size 8 split by shard_map), and Ray workers running the same chunks of 2.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hzd_jax.lab import config, sweep

REPO = Path(__file__).resolve().parents[1]
TEXT = """
name: scale_test
seed: 11
duration: 0.2
chunk_size: 2
record_hz: 100
fixed: {push.time: 0.05, push.duration: 0.1}
random:
  n: 8
  axes:
    plant.mass_scale: {dist: uniform, low: 0.9, high: 1.1}
    push.force: {dist: uniform, low: 0, high: 300}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
"""
METRICS = ("survived", "fail_time", "cause", "vel_rmse", "out_rmse", "tau_rms", "energy", "distance", "steps",
           "slip", "height_min", "tilt_max_deg", "score")


def _cfg(**change):
    return config.from_dict({**yaml.safe_load(TEXT), **change})


def _table(run_dir):
    return sweep.read_table(sweep.table_path(Path(run_dir) / "results"))


def _assert_same_rows(a, b, skip=()):
    assert a.keys() == b.keys()
    for k in a:
        if k not in skip:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    out = tmp_path_factory.mktemp("scale") / "ref"
    s = sweep.run_sweep(_cfg(), out, progress=False)
    return out, s, _table(out)


def test_reference_run(ref):
    out, s, t = ref
    assert s["chunks"] == 4 and list(t["chunk"]) == [0, 0, 1, 1, 2, 2, 3, 3]
    meta = json.loads((out / "run.json").read_text())
    b = meta["batch"]["plane"]
    assert b["batch"] == 2 and b["devices"] == 1 and b["bytes_per_robot"] > 0 and b["budget_bytes"] > 0
    assert len(set(t["vel_rmse"].tolist())) == 8  # every robot different: a lane mix-up would show


@pytest.mark.slow
def test_four_devices_give_the_same_rows(ref, tmp_path):
    """chunk_size 8 on 4 forced host devices: one call of 8 robots, 2 per device, rows identical to the
    one-device run (only the chunk ids differ)."""
    from hzd_jax.xla_flags import CPU_XLA_FLAGS

    _, _, t = ref
    cfg_path = tmp_path / "scale8.yaml"
    cfg_path.write_text(TEXT.replace("chunk_size: 2", "chunk_size: 8"))
    out = tmp_path / "run4"
    env = dict(os.environ, XLA_FLAGS=f"{CPU_XLA_FLAGS} --xla_force_host_platform_device_count=4")
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", "sweep", str(cfg_path), "--out", str(out), "--json",
                        "--no-progress"], cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["batch"]["plane"]["devices"] == 4 and s["batch"]["plane"]["batch"] == 8 and s["chunks"] == 1
    t4 = _table(out)
    _assert_same_rows(t4, t, skip=("chunk",))
    assert list(t4["chunk"]) == [0] * 8


@pytest.mark.slow
def test_ray_workers_give_the_same_rows_and_resume(ref, tmp_path):
    """A local Ray runtime of 2 CPU workers runs the 4 chunks (files written by the workers): rows
    identical to the single process; a resumed run reruns only the missing chunk."""
    ray = pytest.importorskip("ray")
    _, _, t = ref
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env=sweep.ray_runtime_env(local=True))
    try:
        out = tmp_path / "ray"
        s = sweep.run_sweep(_cfg(), out, progress=False, ray_address="local")
        assert s["executor"] == "ray" and s["chunks_run"] == 4
        _assert_same_rows(_table(out), t)
        (out / "chunks" / "chunk_00002.parquet").unlink()
        s = sweep.run_sweep(_cfg(), out, resume=True, progress=False, ray_address="local")
        assert s["chunks_run"] == 1 and s["chunks_skipped"] == 3
        _assert_same_rows(_table(out), t)
        # the tuner's entry: any samples, back as a table (row i = sample i)
        ss = sweep.samples(_cfg())
        r = sweep.run_samples(_cfg(), ss[:4], ray="local", record=True)
        assert list(r["rollout"]) == [0, 1, 2, 3]
        for k in METRICS:
            np.testing.assert_array_equal(r[k], t[k][:4], err_msg=k)
    finally:
        ray.shutdown()


@pytest.mark.slow
def test_other_chunk_sizes_draw_the_same_rollouts(ref, tmp_path):
    """chunk_size 8 on one device (one call 8 wide): the same parameters and noise per rollout id, so
    the same results up to float rounding of the wider call."""
    _, _, t = ref
    out = tmp_path / "run8"
    sweep.run_sweep(_cfg(chunk_size=8), out, progress=False)
    t8 = _table(out)
    for k in config.PARAMS:
        np.testing.assert_array_equal(t8[k], t[k], err_msg=k)
    for k in METRICS:
        if t[k].dtype.kind == "f":
            np.testing.assert_allclose(t8[k], t[k], rtol=1e-3, atol=1e-4, err_msg=k)  # rounding, grown over 0.2 s
        else:  # survived, cause, steps
            np.testing.assert_array_equal(t8[k], t[k], err_msg=k)


@pytest.mark.slow
def test_a_fixed_batch_width_gives_identical_tables_whatever_the_chunks(ref, tmp_path):
    """chunk_size 8 (one chunk) with batch_width 2 runs the calls of the reference (chunks of 2): every column
    of every row identical, floats included (but the chunk id)."""
    _, _, t = ref
    out = tmp_path / "run8w2"
    s = sweep.run_sweep(_cfg(chunk_size=8, batch_width=2), out, progress=False)
    assert s["chunks"] == 1
    _assert_same_rows(t, _table(out), skip=("chunk",))


@pytest.mark.slow
def test_tuner_evaluation_on_ray_equals_this_process():
    """The tuner's evaluation (LabEvaluator, batches of optimizer.chunk_size) on two local Ray workers gives
    the same per-rollout metrics as in this process; a second call reuses the workers' compiled rollouts."""
    ray = pytest.importorskip("ray")
    from hzd_jax.tune.config import from_dict
    from hzd_jax.tune.lab_eval import LabEvaluator

    tune_cfg = from_dict({
        "name": "ray_eval", "params": {"controller.kp_scale": {"low": 0.5, "high": 2, "scale": "log", "start": 1.0}},
        "perturbations": {"fixed": {"terrain.kind": "flat", "push.time": 0.05, "push.duration": 0.1},
                          "random": {"n": 1, "axes": {"push.force": {"dist": "uniform", "low": 0, "high": 300},
                                                      "plant.mass_scale": {"dist": "uniform", "low": 0.8, "high": 1.2}}}},
        "objective": {"time_frac": 1.0},
        "optimizer": {"pairs": 1, "perturbations": 2, "iterations": 1, "horizon": 0.2, "seed": 3, "chunk_size": 2},
        "validation": {"n": 2, "seed": 9}})
    cands = {"controller.kp_scale": np.array([1.0, 0.6])}
    local = LabEvaluator(tune_cfg, "ray_eval")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env=sweep.ray_runtime_env(local=True))
    try:
        remote = LabEvaluator(tune_cfg, "ray_eval", ray="local")
        for seed in (5, 6):  # fresh draws, the same workers
            a = local(cands, seed=seed, n_perturbations=2, horizon=0.2)
            b = remote(cands, seed=seed, n_perturbations=2, horizon=0.2)
            for k in a:
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        assert len(remote.pool.eval_actors) == 2
        remote.pool.close()
    finally:
        ray.shutdown()
