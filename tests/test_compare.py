"""hzd_jax.lab.compare and `hzd compare`: paired comparison of sweeps (synthetic result tables, no simulation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hzd_jax.lab.compare import common, envelopes, fig_envelopes
from hzd_jax.lab.compare import paired as compare


def _table(survived, mass):
    n = len(survived)
    return {"rollout": np.arange(n), "survived": np.asarray(survived, bool),
            "t_survived": np.where(np.asarray(survived, bool), 10.0, 2.0),
            "command.vx": np.tile([0.0, 0.5], n // 2), "plant.mass_scale": np.asarray(mass, float)}


def test_counts_and_axes():
    mass = np.linspace(0.85, 1.15, 12)
    a = _table([1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0], mass)
    b = _table([1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 0], mass)
    r = compare(a, b, bins=3)
    assert r["survival"] == pytest.approx([0.5, 0.25])
    assert (r["both_survive"], r["only_a"], r["only_b"], r["neither"]) == (2, 4, 1, 5)
    assert r["mean_t_survived"] == pytest.approx([6.0, 4.0])
    vx = {row["value"]: row["survival"] for row in r["axes"]["command.vx"]}
    assert vx[0.0] == pytest.approx([0.5, 0.5]) and vx[0.5] == pytest.approx([0.5, 0.0])
    rows = r["axes"]["plant.mass_scale"]  # 12 distinct values: 3 quantile bins of 4
    assert [row["n"] for row in rows] == [4, 4, 4]
    assert rows[0]["survival"] == pytest.approx([1.0, 0.5]) and rows[2]["survival"] == pytest.approx([0.0, 0.25])


def test_unpaired_samples_are_refused():
    a = _table([1, 0], [1.0, 1.1])
    b = _table([1, 0], [1.0, 1.2])
    with pytest.raises(ValueError, match="plant.mass_scale"):
        compare(a, b)


def test_common_rollouts_of_an_interrupted_sweep():
    a = _table([1, 0, 1, 0], [1.0, 1.1, 1.0, 1.1])
    b = {k: v[:2] for k, v in _table([0, 0, 1, 1], [1.0, 1.1, 1.0, 1.1]).items()}  # only its first chunk
    with pytest.raises(ValueError, match="--common"):
        compare(a, b)
    r = compare(*common(a, b))
    assert r["rollouts"] == 2 and r["only_a"] == 1 and r["neither"] == 1


def test_one_factor_at_a_time_sweeps():
    # 2 nominal rows, 2 rows varying mass (1.1), 2 varying push (100 N); per factor only its rows and the nominal
    f = np.array(["nominal"] * 2 + ["plant.mass_scale"] * 2 + ["push.force"] * 2)
    a = _table([1, 1, 0, 0, 1, 1], [1.0, 1.0, 1.1, 1.1, 1.0, 1.0])
    b = _table([1, 1, 1, 1, 0, 1], [1.0, 1.0, 1.1, 1.1, 1.0, 1.0])
    for t in (a, b):
        t.update(factor=f, **{"push.force": np.array([0, 0, 0, 0, 100, 100], float)},
                 cause=np.where(t["survived"], "", "joint_limit"), vel_rmse=np.full(6, 0.1), tau_peak=np.full(6, 5.0))
    r = compare(a, b)
    mass = {row["value"]: (row["n"], row["survival"]) for row in r["axes"]["plant.mass_scale"]}
    assert mass == {1.0: (2, [1.0, 1.0]), 1.1: (2, [0.0, 1.0])}  # the push rows (mass 1.0) are left out
    assert r["envelope"]["plant.mass_scale"] == {"base": 1.0, "tolerated": [[1.0, 1.0], [1.0, 1.1]]}
    assert r["envelope"]["push.force"]["tolerated"] == [[0.0, 100.0], [0.0, 0.0]]
    b["factor"] = f[::-1]
    with pytest.raises(ValueError, match="'factor'"):
        compare(a, b)


def test_envelope_compare_figure(tmp_path):
    f = np.array(["nominal"] * 2 + ["plant.mass_scale"] * 2)
    runs = []
    for surv in ([1, 1, 0, 1], [1, 1, 1, 1]):
        t = _table(surv, [1.0, 1.0, 1.1, 1.1])
        t.update(factor=f, cause=np.where(t["survived"], "", "fall"), vel_rmse=np.full(4, 0.1), tau_peak=np.full(4, 5.0))
        runs.append(t)
    envs = envelopes(runs)
    assert [e[0]["tolerated"] for e in envs] == [[1.0, 1.0], [1.0, 1.1]]  # 1.1: 50 % against 100 %
    out = fig_envelopes(envs, ["a", "b"], tmp_path / "env.png")
    assert out.exists() and out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="factors"):
        envelopes([_table([1, 0], [1.0, 1.1])])


def _factor_run(run_dir, surv):
    """A finished `hzd sweep` run directory holding a one-factor-at-a-time table (nominal x2, mass 1.1 x2)."""
    from hzd_jax.lab.sweep import table_path, write_table

    t = _table(surv, [1.0, 1.0, 1.1, 1.1])
    t.update(factor=np.array(["nominal"] * 2 + ["plant.mass_scale"] * 2),
             cause=np.where(t["survived"], "", "fall"), vel_rmse=np.full(4, 0.1), tau_peak=np.full(4, 5.0))
    run_dir.mkdir()
    write_table(table_path(run_dir / "results"), t)
    return run_dir


def test_cli_compare(tmp_path, capsys):
    from hzd_jax.cli import main

    a = _factor_run(tmp_path / "paper", [1, 1, 0, 1])
    b = _factor_run(tmp_path / "kd2", [1, 1, 1, 1])
    assert main(["compare", str(a), str(b), "--out", str(tmp_path / "cmp"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["baseline"] == "paper" and res["paired"]["kd2"]["only_b"] == 1
    assert res["paired"]["kd2"]["survival"] == pytest.approx([0.75, 1.0])
    assert res["tolerated"]["plant.mass_scale"] == {"paper": [1.0, 1.0], "kd2": [1.0, 1.1]}
    written = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert written["paired"] == res["paired"] and (tmp_path / "cmp" / "envelopes.png").stat().st_size > 10_000
    # bad input: one line naming the problem, exit status 2
    assert main(["compare", str(a)]) == 2
    assert "at least two" in capsys.readouterr().err
    assert main(["compare", str(a), str(tmp_path / "missing")]) == 2
    assert "no results" in capsys.readouterr().err
