"""A small sweep end to end: chunked run, results table, interrupted-and-resumed run giving the same
rows, config mismatch refused, CLI JSON, report (self-contained HTML) and headless rendering.

Its rollouts have the shapes of tests/test_lab_rollout.py's (4 robots x 0.5 s, plane scene), so the
compiled rollout comes from the persistent compilation cache when both run.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from hzd_jax.lab import config, sweep

TEXT = """
name: sweep_test
seed: 5
duration: 0.5
chunk_size: 4
record_hz: 1000
fixed: {push.time: 0.1, push.duration: 0.1}
grid: {push.force: [0, 250]}
random:
  n: 3
  axes:
    plant.mass_scale: {dist: uniform, low: 0.9, high: 1.1}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    cfg_path = root / "sweep_test.yaml"
    cfg_path.write_text(TEXT)
    cfg = config.load_config(cfg_path)
    out = root / "run"
    s = sweep.run_sweep(cfg, out, progress=False, config_path=str(cfg_path))
    return cfg_path, cfg, out, s, sweep.read_table(out / "results.parquet")


def test_summary_and_table(run):
    _, cfg, out, s, t = run
    assert {"rollouts", "survival_rate", "seconds", "results"} <= set(s)
    assert s["rollouts"] == 6 and s["chunks"] == 2 and s["chunks_run"] == 2
    assert list(t["rollout"]) == list(range(6))
    assert list(t["chunk"]) == [0, 0, 0, 0, 1, 1]
    samples = sweep.samples(cfg)
    np.testing.assert_array_equal(t["plant.mass_scale"], [p["plant.mass_scale"] for p in samples])
    np.testing.assert_array_equal(t["push.force"], [0, 0, 0, 250, 250, 250])
    assert s["survival_rate"] == pytest.approx(np.mean(t["survived"]))
    assert t["survived"][:3].all()  # unpushed robots stand
    for col in ("fail_time", "cause", "vel_rmse", "out_rmse", "tau_rms", "tau_peak", "cot", "steps", "slip", "nan"):
        assert col in t
    meta = json.loads((out / "run.json").read_text())
    assert meta["model_hash"] and meta["code_version"] and meta["controller"] == "stand"
    assert meta["library_hash"] is None and list(t["library_hash"]) == [""] * 6  # the standing hold reads no library
    assert json.loads((out / "config.json").read_text()) == config.resolved(cfg)
    # stored trajectories: the worst and best rollouts of the whole table
    z = np.load(out / "trajectories.npz")
    assert int(z["worst/rollout"]) == int(t["rollout"][np.argmin(t["score"])])
    assert int(z["best/rollout"]) == int(t["rollout"][np.argmax(t["score"])])
    assert z["worst/qpos"].shape == (500, 23)


def test_resume_runs_only_missing_chunks(run, tmp_path):
    cfg_path, cfg, out, _, t = run
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    (d / "chunks" / "chunk_00001.parquet").unlink()  # as if interrupted during chunk 1
    (d / "results.parquet").unlink()
    with pytest.raises(ValueError, match="not empty; pass --resume"):
        sweep.run_sweep(cfg, d, progress=False)
    s = sweep.run_sweep(cfg, d, resume=True, progress=False)
    assert s["chunks_run"] == 1 and s["chunks_skipped"] == 1 and s["rollouts_run"] == 2
    t2 = sweep.read_table(d / "results.parquet")
    assert t2.keys() == t.keys()
    for k in t:
        np.testing.assert_array_equal(t2[k], t[k], err_msg=k)  # same rows: draws depend on rollout ids only
    other = config.from_dict({**config.resolved(cfg), "seed": 6})
    with pytest.raises(ValueError, match=r"differs .*\['seed'\]"):
        sweep.run_sweep(other, d, resume=True, progress=False)


def test_cli_json_and_report(run, capsys):
    from hzd_jax.cli import main

    cfg_path, _, out, _, t = run
    assert main(["sweep", str(cfg_path), "--out", str(out), "--resume", "--json", "--no-progress"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["rollouts"] == 6 and s["chunks_skipped"] == 2 and s["results"].endswith("results.parquet")
    assert s["survival_rate"] == pytest.approx(np.mean(t["survived"]))
    assert main(["report", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    page = (out / "report" / "index.html").read_text()
    srcs = re.findall(r'src="([^"]*)"', page)
    assert srcs and all(s.startswith("data:image/") for s in srcs)  # self-contained
    assert len(r["pngs"]) >= 6 and all((out / "report").exists() for _ in r["pngs"])
    assert "Worst cases" in page and "sweep_test" in page
    if r["render_error"]:
        pytest.skip(f"no OpenGL context for mujoco.Renderer: {r['render_error']}")
    import imageio.v3 as iio

    gif = iio.imread(out / "render" / "worst.gif", index=None)
    assert gif.shape[0] == int(np.ceil(500 / 40))  # 0.5 s of 1 kHz frames at 25 fps
    assert gif.std() > 1.0  # not blank
    assert main(["render", str(out), "--which", "median", "--json"]) == 0
    m = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert m["rollout"] == int(np.load(out / "trajectories.npz")["median/rollout"])


def test_one_factor_at_a_time_sweep_and_envelope(tmp_path):
    """factors: the table names each rollout's factor, and the report has the envelope (4 robots x 0.5 s,
    the same compiled rollout as above)."""
    text = TEXT.replace("grid: {push.force: [0, 250]}", "factors: {push.force: [250]}").replace("n: 3", "n: 2")
    cfg = config.from_dict(__import__("yaml").safe_load(text))
    out = tmp_path / "run"
    sweep.run_sweep(cfg, out, progress=False)
    t = sweep.read_table(out / "results.parquet")
    assert list(t["factor"]) == ["nominal"] * 2 + ["push.force"] * 2
    np.testing.assert_array_equal(t["push.force"], [0, 0, 250, 250])
    from hzd_jax.lab.report import make_report

    r = make_report(out, render=False)
    (e,) = r["envelope"]
    assert e["factor"] == "push.force" and e["base"] == 0.0 and [v["value"] for v in e["values"]] == [0.0, 250.0]
    assert [v["survival"] for v in e["values"]] == [float(np.mean(t["survived"][:2])), float(np.mean(t["survived"][2:]))]
    assert "Robustness envelope" in (out / "report" / "index.html").read_text()
    assert any(p.endswith("envelope.png") for p in r["pngs"])


def test_same_rows_whatever_the_chunk_size(run, tmp_path):
    """Determinism across chunkings: the same config and seed with chunk_size 3 (two full chunks)
    against 4 (one full, one padded) give the same sampled parameters, the same outcomes (survived,
    cause, steps) and the same trajectories' rollouts; the float metrics agree to float32 rounding
    (XLA's CPU code differs with the batch width: 3 against 4 moved vel_rmse by up to 1.3e-4 relative)."""
    _, cfg, out, _, t = run
    other = config.from_dict({**config.resolved(cfg), "chunk_size": 3})
    d = tmp_path / "run3"
    s = sweep.run_sweep(other, d, progress=False)
    assert s["chunks"] == 2 and s["rollouts"] == 6
    t3 = sweep.read_table(d / "results.parquet")
    assert t3.keys() == t.keys()
    assert list(t3["chunk"]) == [0, 0, 0, 1, 1, 1]
    for k in t:
        if k == "chunk":
            continue
        if k in sweep.PARAMS or t[k].dtype.kind not in "f":  # parameters, ids, outcomes: identical
            np.testing.assert_array_equal(t3[k], t[k], err_msg=k)
        else:
            np.testing.assert_allclose(t3[k], t[k], rtol=1e-3, atol=1e-5, err_msg=k)
    z4, z3 = np.load(out / "trajectories.npz"), np.load(d / "trajectories.npz")
    for w in ("worst", "best"):
        assert int(z3[f"{w}/rollout"]) == int(z4[f"{w}/rollout"])
