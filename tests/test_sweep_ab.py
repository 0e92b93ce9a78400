"""experiments.sweep_ab: paired comparison of two sweeps (synthetic result tables, no simulation)."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.sweep_ab import common, compare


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
    from experiments.envelope_compare import envelopes, figure

    f = np.array(["nominal"] * 2 + ["plant.mass_scale"] * 2)
    runs = []
    for surv in ([1, 1, 0, 1], [1, 1, 1, 1]):
        t = _table(surv, [1.0, 1.0, 1.1, 1.1])
        t.update(factor=f, cause=np.where(t["survived"], "", "fall"), vel_rmse=np.full(4, 0.1), tau_peak=np.full(4, 5.0))
        runs.append(t)
    envs = envelopes(runs)
    assert [e[0]["tolerated"] for e in envs] == [[1.0, 1.0], [1.0, 1.1]]  # 1.1: 50 % against 100 %
    out = figure(envs, ["a", "b"], tmp_path / "env.png")
    assert out.exists() and out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="factors"):
        envelopes([_table([1, 0], [1.0, 1.1])])
