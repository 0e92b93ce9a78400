"""Solve one HZD gait at (vx, vy): build the NLP, warm-start or guess, run IPOPT, extract a GaitRecord.

    solve_gait(vx, vy, warm_start=None, options=None) -> GaitRecord

The record's stats: success, status (IPOPT's return status), iterations, objective,
seconds, max_constraint_violation, regression_error_ddq, dynamics_residual_mujoco.
"""

from __future__ import annotations

import functools
import os
import time

import casadi as ca
import numpy as np

from ..gaitlib import bezier
from ..gaitlib.record import GaitRecord
from ..model import assets
from ..model.twin import Twin
from ..model.tree import tree_from_mjmodel
from .guess import initial_guess
from .model import WalkingModel
from .problem import LAM_SCALE, NLP_VERSION, ProblemOptions, build_problem, reset_indices

#: IPOPT settings (see benchmarks/gait_solve.py for the measurements behind them)
IPOPT_DEFAULTS = {
    "ipopt.linear_solver": "mumps",
    # METIS fill-reducing ordering (MUMPS's automatic choice is the default, 7): per-iteration CPU time
    # -35 % (two domains) to -55 % (one), and the (0, 0) cold start converges in 21 iterations instead
    # of 342 to a worse point; SPRAL 2.5-4x slower (benchmarks/gait_options.py; docs/results.md).
    "ipopt.mumps_pivot_order": 5,
    "ipopt.tol": 1e-3,  # the authors: tol 1e-3 (CASSIE_FACTS.md); constraints held to 1e-6 below
    "ipopt.constr_viol_tol": 1e-6,
    "ipopt.acceptable_tol": 1e-2,
    "ipopt.acceptable_iter": 10,
    "ipopt.acceptable_constr_viol_tol": 1e-6,
    "ipopt.max_iter": 1000,
    "ipopt.mu_strategy": "adaptive",
    "ipopt.print_level": 0,
    "print_time": False,
    "expand": True,  # SX evaluation: 0.3 s/iteration against 0.9 s for MX (measured, 17 nodes)
    "ipopt.sb": "yes",
}

#: extra IPOPT settings when warm-starting from a neighbour's primal-dual solution
WARM_IPOPT = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-5,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
}

#: CasADi (not IPOPT) options solve_gait passes through from its `options`
SOLVER_OPTIONS = ("expand", "calc_lam_p")

#: vx, vy beyond these are refused before any solve [m/s]
SPEED_LIMIT = 5.0


class GaitOptimizationError(RuntimeError):
    pass


@functools.lru_cache(maxsize=1)
def _walking_model():
    m = assets.load_model("flat")
    return m, WalkingModel(Twin(tree_from_mjmodel(m)))


@functools.lru_cache(maxsize=4)
def _problem(symmetric: bool, opts: ProblemOptions, expand: bool):
    """The NLP of one structure and a dict for its derivative functions (filled by the first solver)."""
    m, wm = _walking_model()
    prob = build_problem(wm, symmetric, opts, m.jnt_range[1:].copy(), m.actuator_ctrlrange[:, 1].copy())
    return prob, {}


#: the derivative functions one solver built, handed to the next solver of the same structure
_DERIVATIVES = (("hess_lag", "nlp_hess_l"), ("jac_g", "nlp_jac_g"), ("grad_f", "nlp_grad_f"))


@functools.lru_cache(maxsize=8)
def _solver(symmetric: bool, opts: ProblemOptions, ipopt_key: tuple):
    """The NLP and its IPOPT solver for one structure, built once per process (vx, vy are parameters).

    Building the exact Hessian and the constraint Jacobian of the expanded graph is most of the
    build (~50 s of ~60 s for two domains, measured); solvers of the same structure that differ in
    IPOPT options only (the cold and the warm-start solver) share those functions.
    """
    sopts = dict(ipopt_key)
    exact = sopts.get("ipopt.hessian_approximation", "exact") == "exact"
    prob, derivs = _problem(symmetric, opts, bool(sopts.get("expand", True)))
    shared = {k: derivs[k] for k, _ in _DERIVATIVES if k in derivs and (exact or k != "hess_lag")}
    solver = ca.nlpsol("hzd", "ipopt", prob.nlp, {**sopts, **shared})
    for k, name in _DERIVATIVES:
        if k not in derivs and solver.has_function(name):
            derivs[k] = solver.get_function(name)
    return prob, solver


def _x0_from_parts(prob, parts: dict) -> np.ndarray:
    x0 = np.concatenate(prob.vars.x0)
    for d in range(len(prob.domains)):
        for name in ("q", "v", "a", "u", "lam", "alpha", "vplus", "Lam", "qpost"):
            prob.vars.set(x0, f"{name}{d}", parts[d][name])
    return x0


def _parts_from_record(rec: GaitRecord, domains, N: int, wm) -> dict:
    """Warm start from a solved gait (resampled to N nodes if needed)."""
    from .model import q_from_qpos

    out = {}
    for d, st in enumerate(domains):
        i = 0 if st == "left" else 1
        t_old = np.linspace(0, 1, rec.qpos.shape[1])
        t_new = np.linspace(0, 1, N)

        def rs(arr):
            return np.stack([np.interp(t_new, t_old, arr[:, j]) for j in range(arr.shape[1])], 0)

        qs = np.stack([q_from_qpos(rec.qpos[i, k]) for k in range(rec.qpos.shape[1])], 0)
        extra = rec.meta.get("solver_extra", {})
        # the configuration after this domain's impact = the next domain's first node (relabeled)
        qpost = q_from_qpos(rec.qpos[1 - i, 0])
        qpost[list(reset_indices(st)[:2])] = 0.0
        out[d] = dict(q=rs(qs), v=rs(rec.qvel[i]), a=rs(rec.qacc[i]), u=rs(rec.ctrl[i]),
                      # the record stores forces in N, the NLP in units of LAM_SCALE N
                      lam=rs(np.asarray(extra["lam_nodes"])[i]) / LAM_SCALE if "lam_nodes" in extra else np.zeros((9, N)),
                      alpha=rec.alpha[i], vplus=np.asarray(extra.get("vplus", np.zeros((2, 22))))[i] if extra else np.zeros(22),
                      Lam=np.asarray(extra.get("Lam", np.zeros((2, 9))))[i] if extra else np.zeros(9),
                      qpost=qpost)
    return out


def problem_options(options: dict) -> ProblemOptions:
    """The ProblemOptions named in a solve's `options` (lists become tuples: YAML and JSON have no tuples).

    Every key must be an IPOPT option ("ipopt.*"), one of SOLVER_OPTIONS or a ProblemOptions field;
    anything else raises ValueError (a misspelt bound would otherwise build a default library).
    """
    fields = ProblemOptions.__dataclass_fields__
    unknown = sorted(k for k in options if k not in fields and not k.startswith("ipopt.") and k not in SOLVER_OPTIONS)
    if unknown:
        raise ValueError(f"unknown solver option(s) {unknown}; allowed: 'ipopt.*', {list(SOLVER_OPTIONS)} "
                         f"and the ProblemOptions fields {list(fields)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in options.items() if k in fields}
    return ProblemOptions(**kw)


def solve_gait(vx: float, vy: float, warm_start: GaitRecord | None = None, options: dict | None = None) -> GaitRecord:
    """Optimize one periodic compliant walking gait at average step velocity (vx, vy) [m/s]."""
    for name, v in (("vx", vx), ("vy", vy)):
        if not np.isfinite(v) or abs(v) > SPEED_LIMIT:
            raise ValueError(f"{name} = {v} m/s is outside [-{SPEED_LIMIT}, {SPEED_LIMIT}] m/s")
    options = dict(options or {})
    popts = problem_options(options)
    ipopt = dict(IPOPT_DEFAULTS)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    symmetric = float(vy) == 0.0
    duals = None
    if warm_start is not None:
        ex = warm_start.meta.get("solver_extra", {})
        # same structure (the optional posture constraints change the constraint count, not the version)
        p0 = _problem(symmetric, popts, bool(options.get("expand", True)))[0]
        if (ex.get("symmetric") == symmetric and "lam_x" in ex and ex.get("nodes") == popts.nodes
                and ex.get("nlp_version") == NLP_VERSION and len(ex["x"]) == p0.vars.n
                and len(ex["lam_g"]) == p0.cons.n):
            duals = (np.asarray(ex["x"]), np.asarray(ex["lam_x"]), np.asarray(ex["lam_g"]))
            ipopt.update(WARM_IPOPT)
    # the caller's options last: they may also change the warm-start settings
    ipopt.update({k: v for k, v in options.items() if k.startswith("ipopt.") or k in SOLVER_OPTIONS})
    t0, c0 = time.perf_counter(), time.process_time()
    prob, solver = _solver(symmetric, popts, tuple(sorted(ipopt.items())))
    t_build, c_build = time.perf_counter() - t0, time.process_time() - c0
    m, wm = _walking_model()
    N = popts.nodes
    if warm_start is not None:
        parts = _parts_from_record(warm_start, prob.domains, N, wm)
    else:
        parts = initial_guess(wm, m, prob.domains, vx, vy, N, popts.step_time)
    x0 = _x0_from_parts(prob, parts)
    lbx, ubx = np.concatenate(prob.vars.lb), np.concatenate(prob.vars.ub)
    x0 = np.clip(x0, lbx, ubx)
    lbg, ubg = np.concatenate(prob.cons.lb), np.concatenate(prob.cons.ub)
    kw = {}
    if duals is not None:  # same structure: start from the neighbour's primal and dual solution
        x0 = np.clip(duals[0], lbx, ubx)
        kw = {"lam_x0": duals[1], "lam_g0": duals[2]}
    t1, c1 = time.perf_counter(), time.process_time()
    sol = solver(x0=x0, p=[vx, vy], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **kw)
    t_solve, c_solve = time.perf_counter() - t1, time.process_time() - c1
    st = solver.stats()
    x = np.asarray(sol["x"]).ravel()
    g = np.asarray(sol["g"]).ravel()
    viol = prob.cons.violations(g)
    bound_viol = float(max(np.maximum(lbx - x, 0).max(), np.maximum(x - ubx, 0).max()))
    stats = {
        "success": bool(st["success"]),
        "status": str(st["return_status"]),
        "iterations": int(st["iter_count"]),
        "objective": float(sol["f"]),
        "seconds": t_solve,
        "cpu_seconds": c_solve,  # this process's CPU time in the solve (less sensitive to a shared machine)
        "build_seconds": t_build,
        "build_cpu_seconds": c_build,
        "max_constraint_violation": float(max(max(viol.values()), bound_viol)),
        "violation_by_group": viol,
        # where the solve's time went: CasADi's wall and CPU time per NLP function (all calls); the
        # rest of `seconds` is IPOPT itself, mostly the linear solver
        "timing": {k[2:]: float(v) for k, v in st.items() if k.startswith(("t_wall_", "t_proc_"))},
    }
    rec = extract_record(prob, wm, m, x, stats, vx, vy)
    rec.meta["solver_extra"].update(symmetric=symmetric, nodes=popts.nodes, nlp_version=NLP_VERSION, x=x.tolist(),
                                    lam_x=np.asarray(sol["lam_x"]).ravel().tolist(),
                                    lam_g=np.asarray(sol["lam_g"]).ravel().tolist())
    return rec


def _pre_reset(wm, q_end: np.ndarray, qpost: np.ndarray, stance: str) -> np.ndarray:
    """qpos (23,) of qpost with the reset coordinates (old stance springs, tarsus) as before the impact."""
    q = np.asarray(qpost, float).copy()
    idx = list(reset_indices(stance))
    q[idx] = np.asarray(q_end, float)[idx]
    return np.asarray(wm.fqpos(q)).ravel()


def extract_record(prob, wm, m, x: np.ndarray, stats: dict, vx: float, vy: float) -> GaitRecord:
    """Turn the NLP solution into a GaitRecord (both domains; the mirror fills the other for vy = 0)."""
    from ..model import mirror

    opts = prob.opts
    N, T = opts.nodes, opts.step_time
    tau = np.linspace(0, 1, N)
    V = prob.vars
    Rq, Rv, Ru = mirror.qpos_matrix(), mirror.qvel_matrix(), mirror.actuator_matrix()
    per = {}
    for d, st in enumerate(prob.domains):
        Q = V.get(x, f"q{d}")
        per[st] = dict(
            qpos=np.stack([np.asarray(wm.fqpos(Q[:, k])).ravel() for k in range(N)], 0),
            qvel=V.get(x, f"v{d}").T, qacc=V.get(x, f"a{d}").T, ctrl=V.get(x, f"u{d}").T,
            lam=(LAM_SCALE * V.get(x, f"lam{d}")).T, alpha=V.get(x, f"alpha{d}"),
            vplus=V.get(x, f"vplus{d}"), Lam=V.get(x, f"Lam{d}"),
            # the physical configuration at the impact that ends this domain (before the relabeling
            # puts the old stance springs at rest), translated to the new stance sole, as qpos
            q_impact=_pre_reset(wm, Q[:, N - 1], V.get(x, f"qpost{d}"), st),
        )
    if "right" not in per:
        L = per["left"]
        lam_m = L["lam"].copy()
        # stance sole wrench (x, y, z, pitch, yaw) mirrors as (x, -y, z, pitch, -yaw); rods swap
        lam_m[:, 1] *= -1
        lam_m[:, 4] *= -1
        lam_m[:, [5, 6]] = L["lam"][:, [6, 5]]
        per["right"] = dict(qpos=L["qpos"] @ Rq.T, qvel=L["qvel"] @ Rv.T, qacc=L["qacc"] @ Rv.T,
                            ctrl=L["ctrl"] @ Ru.T, lam=lam_m,
                            alpha=L["alpha"] * mirror.OUTPUT_SIGN[:, None], vplus=Rv @ L["vplus"], Lam=L["Lam"],
                            q_impact=L["q_impact"] @ Rq.T)
    order = ("left", "right")
    stack = lambda k: np.stack([per[s][k] for s in order], 0)  # noqa: E731
    qpos, qvel, qacc, ctrl, lam = (stack(k) for k in ("qpos", "qvel", "qacc", "ctrl", "lam"))
    fit = lambda Y: bezier.fit(tau, np.moveaxis(Y, 1, 2))  # noqa: E731  (2, N, k) -> (2, k, 7)
    ddq, err_ddq = fit(qacc)
    p_xy, _ = fit(qpos[:, :, :2])
    v_xy, _ = fit(qvel[:, :, :2])
    u, _ = fit(ctrl)
    # wrench [achilles L, achilles R, sole fx, fy, fz, my, mz]
    wrench = np.concatenate([lam[:, :, 5:7], lam[:, :, 0:3], lam[:, :, 3:5]], axis=2)
    lam_c, _ = fit(wrench)
    stats = dict(stats)
    stats["regression_error_ddq"] = float(err_ddq)
    # the paper's cost (eq. 15) alone, both domains, trapezoid; the regulariser excluded
    from .model import quat_to_euler_np

    w = np.full(N, T / (N - 1))
    w[0] = w[-1] = w[0] / 2
    gear = m.actuator_gear[:, 0]
    phi = np.array([[quat_to_euler_np(qpos[i, k, 3:7]) for k in range(N)] for i in range(2)])
    stats["cost_eq15"] = float(sum(
        (w * (opts.c_u * ((ctrl[i] * gear) ** 2).sum(1) + (np.asarray(opts.c_phi) * phi[i] ** 2).sum(1))).sum()
        for i in range(2)))
    # x0 of domain s: the physical state right after the impact that starts it: the configuration
    # of that impact (the previous domain's end, springs of the new swing leg still deflected, so
    # its foot is on the ground) with the post-impact velocity. Domain order is left, right, so the
    # impact that starts domain s ends the other one.
    x0_q = np.stack([per["right"]["q_impact"], per["left"]["q_impact"]], 0)
    rec = GaitRecord(
        vx=float(vx), vy=float(vy), alpha=stack("alpha"), ddq=ddq, p_xy=p_xy, v_xy=v_xy, u=u, lam=lam_c,
        x0=np.concatenate([x0_q, qvel[:, 0]], axis=1), t=np.tile(tau * T, (2, 1)), qpos=qpos, qvel=qvel,
        qacc=qacc, ctrl=ctrl, wrench=wrench, stats=stats,
        meta={"model_hash": assets.file_hash(), "nodes": N, "step_time": T, "cost": {"c_u": opts.c_u, "c_phi": list(opts.c_phi)},
              "symmetric": len(prob.domains) == 1, "mu": opts.mu,
              "solver_extra": {"lam_nodes": lam.tolist(), "vplus": stack("vplus").tolist(), "Lam": stack("Lam").tolist()}},
    )
    from .check import dynamics_residual_mujoco

    rec.stats["dynamics_residual_mujoco"] = dynamics_residual_mujoco(m, rec)
    return rec
