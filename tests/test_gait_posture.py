"""The gait NLP's optional posture bounds (issue 25, a crouched library): they reach ProblemOptions
from a build config's solver_options, they leave the default problem as the shipped gaits were
solved in, and they bind."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from hzd_jax.gait import optimize
from hzd_jax.gait.problem import ProblemOptions
from hzd_jax.gaitbuild.config import load_config
from hzd_jax.gaitlib import bezier
from hzd_jax.gaitlib.record import GaitRecord
from hzd_jax.model import spec
from hzd_jax.model.assets import model_dir

CROUCHED = "configs/gait_library_crouched.yaml"
SHIPPED_GAIT = "gaits/single/gait_vx+0.00_vy+0.00.npz"  # solved with the default problem (one domain)


def _root():
    return model_dir().parent


def test_crouched_config_reaches_problem_options():
    cfg = load_config(_root() / CROUCHED)
    po = optimize.problem_options(cfg.solver_options)
    assert po.pelvis_height_max < 0.9 and po.stance_leg_length is not None
    assert po.step_width[0] > ProblemOptions().step_width[0]
    hash(po)  # YAML lists became tuples: the options key the solver cache
    # IPOPT options do not touch the problem
    assert optimize.problem_options({"ipopt.max_iter": 5, "expand": True}) == ProblemOptions()


def test_bent_config_only_shortens_the_stance_leg():
    """configs/gait_library_bent.yaml (the second library of issue 25): the stance leg bound, nothing else."""
    po = optimize.problem_options(load_config(_root() / "configs/gait_library_bent.yaml").solver_options)
    assert po.stance_leg_length == (0.80, 0.86)
    assert dataclasses.replace(po, stance_leg_length=None) == ProblemOptions()


def test_misspelt_solver_option_is_refused():
    with pytest.raises(ValueError, match="pelvis_heigth_max"):
        optimize.problem_options({"pelvis_heigth_max": 0.88})


def _bounds_and_g(opts: ProblemOptions, rec: GaitRecord):
    prob, _ = optimize._problem(True, opts, True)
    x = np.asarray(rec.meta["solver_extra"]["x"])
    g = np.asarray(ca.Function("g", [prob.nlp["x"], prob.nlp["p"]], [prob.nlp["g"]])(x, [rec.vx, rec.vy])).ravel()
    lbx, ubx = np.concatenate(prob.vars.lb), np.concatenate(prob.vars.ub)
    return prob, x, g, lbx, ubx


def test_default_problem_is_the_one_the_shipped_gaits_solved():
    """The shipped solution (independent of this code: stored by the solve) fits the default problem:
    same variable and constraint counts, inside every bound, constraints held to IPOPT's tolerance."""
    rec = GaitRecord.load(_root() / SHIPPED_GAIT)
    ex = rec.meta["solver_extra"]
    prob, x, g, lbx, ubx = _bounds_and_g(ProblemOptions(), rec)
    assert (prob.vars.n, prob.cons.n) == (len(ex["x"]), len(ex["lam_g"]))
    assert "stance_leg_length" not in prob.cons.groups
    assert np.all(x >= lbx - 1e-6) and np.all(x <= ubx + 1e-6)  # IPOPT relaxes bounds by ~1e-8 relative
    assert max(prob.cons.violations(g).values()) < 1e-6

    # the crouched options bind on that straight-legged gait: its pelvis is above 0.88 m, its
    # stance leg longer than the bound, and the added group is the leg length on y^d at every node
    crouch = optimize.problem_options(load_config(_root() / CROUCHED).solver_options)
    pc, x, g, lbx, ubx = _bounds_and_g(crouch, rec)
    assert pc.cons.n == prob.cons.n + crouch.nodes
    z = pc.vars.get(x, "q0")[2]
    assert z.max() > crouch.pelvis_height_max
    assert np.any(x > ubx + 1e-3)
    il = spec.OUTPUT_NAMES.index("stance_leg_length")
    yd = (bezier.basis(np.linspace(0, 1, crouch.nodes)) @ rec.alpha[0].T)[:, il]
    assert yd.max() > crouch.stance_leg_length[1]
    assert pc.cons.violations(g)["stance_leg_length"] == pytest.approx(yd.max() - crouch.stance_leg_length[1], abs=1e-6)


def test_torque_margin_scales_the_motor_bounds(mj_model):
    prob, _ = optimize._problem(True, optimize.problem_options({"torque_margin": 0.8}), True)
    lim = mj_model.actuator_ctrlrange[:, 1]
    i, shape = prob.vars.blocks["u0"]
    ub = np.concatenate(prob.vars.ub)[i:i + int(np.prod(shape))].reshape(shape, order="F")
    np.testing.assert_allclose(ub, 0.8 * lim[:, None] * np.ones(shape))


def test_joint_margin_narrows_the_motor_joint_ranges_only(mj_model):
    base, _ = optimize._problem(True, optimize.problem_options({}), True)
    prob, _ = optimize._problem(True, optimize.problem_options({"joint_margin": 0.05}), True)
    rng = mj_model.jnt_range[1:]
    motor = np.array([j in spec.ACTUATED_JOINTS for s in spec.SIDES for j in spec.LEG_JOINTS])
    for block in ("q0", "qpost0"):
        i, shape = prob.vars.blocks[block]
        n = int(np.prod(shape))
        for p, want_lo, want_hi in ((base, rng[:, 0], rng[:, 1]),
                                    (prob, rng[:, 0] + 0.05 * motor, rng[:, 1] - 0.05 * motor)):
            lb = np.concatenate(p.vars.lb)[i:i + n].reshape(shape, order="F")
            ub = np.concatenate(p.vars.ub)[i:i + n].reshape(shape, order="F")
            lb, ub = lb.reshape(22, -1), ub.reshape(22, -1)
            np.testing.assert_allclose(lb[6:], np.broadcast_to(want_lo[:, None], lb[6:].shape))
            np.testing.assert_allclose(ub[6:], np.broadcast_to(want_hi[:, None], ub[6:].shape))
    with pytest.raises(ValueError, match="joint_margin"):
        optimize._problem(True, optimize.problem_options({"joint_margin": 0.5}), True)
