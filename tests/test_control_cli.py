"""`hzd walk`: clear errors for bad input, and the JSON summary of a short walk (slow: compiles the controller)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hzd_jax import cli

GAITS = sorted((Path(__file__).resolve().parents[1] / "gaits").glob("**/*.npz"))


def test_walk_bad_inputs_are_one_clear_line(capsys, tmp_path):
    assert cli.main(["walk", "--gait", "/nonexistent/gait.npz", "--seconds", "1"]) == 2
    err = capsys.readouterr().err
    assert "/nonexistent/gait.npz" in err and "Traceback" not in err
    bad = tmp_path / "sched.json"
    bad.write_text(json.dumps({"segments": [{"t": 0, "vx": 0.1}]}))
    if GAITS:
        assert cli.main(["walk", "--gait", str(GAITS[0]), "--schedule", str(bad), "--seconds", "1"]) == 2
        err = capsys.readouterr().err
        assert "segments[0].vy" in err and str(bad) in err
    for flag, text in (("--kp", "1,2,3"), ("--kd", "1,2,3,4,5,6,7,8,x"), ("--kp", "1,1,1,1,1,1,1,1,-1")):
        assert cli.main(["walk", "--seconds", "1", flag, text]) == 2
        err = capsys.readouterr().err
        assert flag in err and text in err and "swing_foot_pitch" in err and "Traceback" not in err
    assert cli.main(["walk", "--seconds", "1", "--pd-coupling", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "--pd-coupling" in err and "1.5" in err and "Traceback" not in err
    from hzd_jax.commands.walk import load_schedule

    bad.write_text(json.dumps({"segments": [{"t": 0, "vx": 0.1, "vy": 0}, {"t": 0, "vx": 0.2, "vy": 0}]}))
    with pytest.raises(ValueError, match="must increase"):
        load_schedule(bad)
    good = tmp_path / "ok.json"
    good.write_text(json.dumps({"segments": [{"t": 0, "vx": 0.1, "vy": 0}, {"t": 5, "vx": 0.5, "vy": -0.3}]}))
    times, cmds = load_schedule(good)
    assert times.tolist() == [0.0, 5.0] and cmds.tolist() == [[0.1, 0.0], [0.5, -0.3]]


@pytest.mark.slow
@pytest.mark.skipif(not GAITS, reason="no gait file in gaits/")
def test_walk_json_keys(tmp_path):
    kp = "900,500,300,250,200,200,200,200,50"
    r = subprocess.run([sys.executable, "-m", "hzd_jax.cli", "walk", "--gait", str(GAITS[0]), "--seconds", "0.3",
                        "--engine", "mujoco", "--kp", kp, "--pd-coupling", "1", "--plots", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode in (0, 1), r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    for k in ("survived", "seconds_walked", "velocity_error", "output_rms", "peak_torque"):
        assert k in s
    assert set(s["output_rms"]) == set(__import__("hzd_jax.model.spec", fromlist=["x"]).OUTPUT_NAMES)
    assert len(s["peak_torque"]) == 10 and all(v >= 0 for v in s["peak_torque"].values())
    assert all(Path(p).exists() for p in s["plots"])
    assert s["kp"] == [float(v) for v in kp.split(",")] and s["kd"][8] == 2.0  # --kp used, K_d the paper's
    assert s["pd_coupling"] == 1.0
