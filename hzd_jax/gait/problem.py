"""The HZD gait NLP (paper eq. 16): variables, constraints, cost, as named parts.

Direct collocation, trapezoidal, N nodes per single-support domain of T = 0.4 s.
Per node k: q (22), v (22), a (22), u (10) motor torques [N m], lam (9) constraint
forces in units of LAM_SCALE N. Per domain: alpha (9, 7) Bézier coefficients of
the desired outputs, and the impact at its end: v+ (22) and the impulse Lam (9).

Constraints (per domain with stance s, swing w):
  collocation      q_{k+1} - q_k = h/2 (qdot_k + qdot_{k+1}),  v_{k+1} - v_k = h/2 (a_k + a_{k+1})
  dynamics         D a + H = B u + J^T lam                                 (eq. 1), every node
  holonomic        J a + Jdot v = 0 (stance sole 5, achilles 2, swing springs 2), every node;
                   the swing leg's achilles rod closed at the first node (eta = 0); the rest of the
                   position/velocity level follows from the impact and the periodicity
  virtual          y^a(q_k) = y^d(alpha, tau_k) every node; dy^a = dy^d at the first node
                   (impact invariance, eq. 14, with the impact map below)
  impact           swing sole on the ground (z = 0, yaw = 0) at the last node; the relabeling puts
                   the new swing leg's springs at rest (paper Sec. II-C, "the relabeling matrix
                   accounts for the assumption that the spring on the swing leg is at its rest
                   deflection"): q+ = q- translated, with that leg's shin and heel spring = 0 and its
                   tarsus re-solved so the rod stays closed (variable qpost); plastic impact at q+
                   D (v+ - v-) = J'^T Lam, J' v+ = 0 with the next domain's constraints (eq. 8)
  periodicity      next domain's first state = (qpost, v+); for vy = 0 one domain and the mirror
                   relabeling R (eq. 7): first state = R(next first state)
  Table I          average step velocity = (vx, vy); pelvis height >= 0.80 m; mid-step swing
                   clearance >= 0.14 m; impact velocity in (-0.40, -0.10) m/s; step width in
                   (0.14, 0.35) m; swing foot pitch = 0 (alpha row = 0); friction cone mu = 0.6;
                   foot moment |my| <= l/2 fz (eq. 4); yaw moment |mz| <= mu l/2 fz; fz >= 0
                   (stance forces and the impact impulse alike); motor torque limits; joint limits;
                   swing toe and heel above ground (in the first quarter of the step down to
                   -liftoff_allowance: the undeflected swing foot starts below the real one by the
                   old stance springs' deflection, ~2.4 cm; the real foot lifts as they extend).
  posture          optional (ProblemOptions, off by default): pelvis height <= pelvis_height_max,
                   |pelvis pitch| <= pelvis_pitch_max, stance leg length in stance_leg_length,
                   |u| <= torque_margin x the motor limits, motor joints joint_margin inside their ranges
Cost: integral of c_u |u_joint|^2 + c_phi . phi_b^2 (eq. 15), c_u = 1e-4, c_phi = (20, 1, 30),
plus a small smoothness regulariser on the node accelerations (ProblemOptions.c_da).

The swing leg's springs are locked at rest (eq. 6, q_s = q_hs = 0). An earlier version locked them
at the deflection of the impact that began the domain (no configuration jump); measured in
MuJoCo, the unloaded swing leg's springs relax to rest within ~20 ms, which put the real swing
foot 2.3-2.5 cm below the plan all through the swing and made it strike at tau 0.86-0.90
(hzd_jax/gait/README.md).
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from ..gaitlib import bezier
from ..model import mirror, spec
from .model import WalkingModel

LAM_SCALE = 100.0  # [N] unit of the constraint-force variables
C_U = 1e-4
C_PHI = (20.0, 1.0, 30.0)
MU = 0.6
STEP_TIME = 0.4


@dataclasses.dataclass(frozen=True)
class ProblemOptions:
    """Transcription and Table I parameters.

    nodes: collocation nodes per domain (odd, so there is a mid-step node)
    """

    nodes: int = 17
    step_time: float = STEP_TIME
    pelvis_height_min: float = 0.80
    #: upper bound of the pelvis height [m] (1.2: the joint-space box of the default problem)
    pelvis_height_max: float = 1.2
    #: |pelvis pitch| bound [rad] (0.5: the default box on all three Euler angles)
    pelvis_pitch_max: float = 0.5
    #: (min, max) of the stance leg length output [m] at every node, or None (no constraint): a
    #: crouched posture (the default optimum walks nearly straight-legged, 0.90-0.92 m)
    stance_leg_length: tuple | None = None
    #: fraction of the motor torque limits the plan may use (1.0: the limits): headroom for feedback.
    #: A crouched gait at (0.5, 0) planned the knee at its 12.2 N m limit mid-stance (measured).
    torque_margin: float = 1.0
    #: distance [rad] the plan keeps from both ends of every motor joint's range (0: the ranges):
    #: headroom for feedback. Every shipped straight-legged gait plans the knee at its straight
    #: stop and the fast ones the hip roll within 0.05-0.10 rad of its range (measured).
    joint_margin: float = 0.0
    clearance_min: float = 0.14
    impact_velocity: tuple = (-0.40, -0.10)
    step_width: tuple = (0.14, 0.35)
    mu: float = MU
    c_u: float = C_U
    c_phi: tuple = C_PHI
    #: weight of the regulariser sum |a_{k+1} - 2 a_k + a_{k-1}|^2: trapezoidal collocation leaves a
    #: node-to-node zig-zag of a that v does not see, and the optimizer uses it to lower the torque
    #: cost (measured without it: +-50 rad/s^2 on the swing knee, Bézier regression error 12.9
    #: rad/s^2). The second difference costs a smooth a almost nothing and a zig-zag 16x its square.
    c_dda: float = 1e-4
    #: how far below the ground the undeflected swing toe/heel may be at tau = 0, ramped to 0 at
    #: tau = liftoff_tau [m]
    liftoff_allowance: float = 0.03
    liftoff_tau: float = 0.25
    #: fraction of eq. 4's foot-moment bound (l/2) fz the plan may use (the centre of pressure within
    #: the middle part of the foot). With 1.0 the optimum sat on the bound at lift-off and
    #: touch-down, and in MuJoCo the passive-in-PD stance foot rolled onto its heel (toe up 2-13 cm
    #: within 5 s, measured) and the robot fell.
    foot_moment_margin: float = 0.5


#: bump when the NLP's variables or constraints change (warm starts from another version use the
#: primal trajectories only)
NLP_VERSION = 6


def reset_indices(side: str) -> tuple[int, int, int]:
    """Indices in q (22,) of the shin spring, heel spring and tarsus of `side` (the relabeling's reset)."""
    return tuple(spec.qvel_index(side, j) for j in ("shin", "heel_spring", "tarsus"))


def mirror_q22() -> np.ndarray:
    """The relabeling R on the optimizer's chart q (22,) (Euler angles instead of a quaternion)."""
    Rv = mirror.qvel_matrix()  # same sign pattern: (x, -y, z), (-roll, pitch, -yaw), legs swapped
    return Rv.copy()


class VarSet:
    """Named blocks of the decision vector with bounds and initial values."""

    def __init__(self):
        self.blocks: dict[str, tuple[int, tuple]] = {}
        self.syms: list = []
        self.lb: list = []
        self.ub: list = []
        self.x0: list = []
        self.n = 0

    def add(self, name: str, shape: tuple, lb=-np.inf, ub=np.inf, x0=0.0):
        size = int(np.prod(shape))
        s = ca.MX.sym(name, size)
        self.blocks[name] = (self.n, shape)
        self.n += size
        self.syms.append(s)
        for lst, val in ((self.lb, lb), (self.ub, ub), (self.x0, x0)):
            lst.append(np.broadcast_to(np.asarray(val, float), shape).reshape(-1, order="F"))
        return ca.reshape(s, *shape) if len(shape) == 2 else s

    def vector(self):
        return ca.vertcat(*self.syms)

    def get(self, x: np.ndarray, name: str) -> np.ndarray:
        i, shape = self.blocks[name]
        return np.asarray(x[i:i + int(np.prod(shape))]).reshape(shape, order="F")

    def set(self, arr: np.ndarray, name: str, value) -> None:
        i, shape = self.blocks[name]
        arr[i:i + int(np.prod(shape))] = np.broadcast_to(np.asarray(value, float), shape).reshape(-1, order="F")


class ConSet:
    """Named groups of constraints g with bounds."""

    def __init__(self):
        self.g, self.lb, self.ub, self.groups = [], [], [], {}
        self.n = 0

    def add(self, name: str, expr, lb=0.0, ub=0.0):
        expr = ca.vec(expr)
        k = expr.shape[0]
        self.groups.setdefault(name, []).append((self.n, k))
        self.n += k
        self.g.append(expr)
        self.lb.append(np.broadcast_to(np.asarray(lb, float), (k,)).copy())
        self.ub.append(np.broadcast_to(np.asarray(ub, float), (k,)).copy())

    def violations(self, gval: np.ndarray) -> dict:
        lb, ub = np.concatenate(self.lb), np.concatenate(self.ub)
        viol = np.maximum(lb - gval, 0) + np.maximum(gval - ub, 0)
        return {name: float(max(viol[i:i + k].max(initial=0) for i, k in parts)) for name, parts in self.groups.items()}


@dataclasses.dataclass
class Problem:
    nlp: dict
    vars: VarSet
    cons: ConSet
    domains: tuple  # stance side of each domain, in order
    opts: ProblemOptions


def build_problem(wm: WalkingModel, symmetric: bool, opts: ProblemOptions, joint_range: np.ndarray,
                  torque_limit: np.ndarray) -> Problem:
    """The NLP for one structure (symmetric: one domain + relabeling; else two domains).

    The commanded (vx, vy) is the NLP parameter p, so one solver serves every speed.
    """
    N, T = opts.nodes, opts.step_time
    h = T / (N - 1)
    tau = np.linspace(0.0, 1.0, N)
    Bz = bezier.basis(tau)  # (N, 7)
    dB = bezier.basis(tau, 5) @ _diff_matrix()  # d/dtau basis (N, 7)
    P = ca.MX.sym("p", 2)  # (vx, vy) [m/s]
    domains = ("left",) if symmetric else ("left", "right")
    V, C = VarSet(), ConSet()
    pmax = opts.pelvis_pitch_max
    jr = np.array(joint_range, float)  # rows: the leg joints, qpos 7..22
    jr[np.array(spec.ACTUATED_QPOS) - spec.QPOS_LEG0["left"]] += opts.joint_margin * np.array([1.0, -1.0])
    if np.any(jr[:, 0] >= jr[:, 1]):
        raise ValueError(f"joint_margin {opts.joint_margin} leaves a motor joint no range")
    qlo = np.r_[-np.inf, -np.inf, opts.pelvis_height_min, -0.5, -pmax, -0.5, jr[:, 0]]
    qhi = np.r_[np.inf, np.inf, opts.pelvis_height_max, 0.5, pmax, 0.5, jr[:, 1]]
    qdot = wm.qdot.map(N)
    cost = 0
    D = {}
    widths = []
    for d, st in enumerate(domains):
        sw = spec.other(st)
        Q = V.add(f"q{d}", (22, N), np.tile(qlo[:, None], N), np.tile(qhi[:, None], N))
        Vv = V.add(f"v{d}", (22, N), -20, 20)
        A = V.add(f"a{d}", (22, N), -400, 400)
        ulim = opts.torque_margin * torque_limit
        U = V.add(f"u{d}", (10, N), np.tile(-ulim[:, None], N), np.tile(ulim[:, None], N))
        Lm = V.add(f"lam{d}", (9, N))
        al_lb = np.full((9, 7), -np.inf)
        al_ub = np.full((9, 7), np.inf)
        al_lb[8], al_ub[8] = 0.0, 0.0  # swing foot pitch = 0 (Table I)
        alpha = V.add(f"alpha{d}", (9, 7), al_lb, al_ub)
        vplus = V.add(f"vplus{d}", (22,), -20, 20)
        Lam = V.add(f"Lam{d}", (9,))
        qpost = V.add(f"qpost{d}", (22,), qlo, qhi)
        D[d] = dict(Q=Q, V=Vv, A=A, U=U, L=Lm, alpha=alpha, vplus=vplus, Lam=Lam, qpost=qpost, st=st, sw=sw)

        # --- collocation
        qd = qdot(Q, Vv)
        C.add("collocation_q", Q[:, 1:] - Q[:, :-1] - h / 2 * (qd[:, 1:] + qd[:, :-1]))
        C.add("collocation_v", Vv[:, 1:] - Vv[:, :-1] - h / 2 * (A[:, 1:] + A[:, :-1]))
        # --- dynamics (scaled by 1/10)
        C.add("dynamics", wm.dyn(st).map(N)(Q, Vv, A, U, LAM_SCALE * Lm) / 10.0)
        # --- holonomic: acceleration level everywhere, achilles closed at the first node
        _, _, hola = wm.hol(st)
        C.add("holonomic_acc", hola.map(N)(Q, Vv, A) / 10.0)
        hol, _, _ = wm.hol(st)
        # The rod of the swing leg (reset by the relabeling, its tarsus re-solved) is closed at the first
        # node. The stance leg's rod is not restated: it was closed at the previous domain's start and
        # held by J a + Jdot v = 0 and J v+ = 0 since; restating it left the equality Jacobian with a
        # singular value of 3e-10 (measured) and IPOPT's multipliers exploding (inf_du ~1e6 at the
        # previous solution, slow or failed warm starts).
        rod_sw = 5 + spec.SIDES.index(sw)
        C.add("achilles_closed", hol(Q[:, 0])[rod_sw] * 100.0)
        # --- contact forces: friction cone, unilateral, foot moment (eq. 4)
        fx, fy, fz, my = Lm[0, :], Lm[1, :], Lm[2, :], Lm[3, :]  # stance sole force x, y, z and pitch moment
        C.add("unilateral", fz, 0.0, np.inf)
        C.add("friction_cone", opts.mu ** 2 * fz ** 2 - fx ** 2 - fy ** 2, 0.0, np.inf)
        half = spec.FOOT_LENGTH / 2
        cop = opts.foot_moment_margin * half
        C.add("foot_moment", ca.vertcat(cop * fz - my, cop * fz + my), 0.0, np.inf)
        # yaw moment within what friction at toe and heel can hold, |mz| <= mu l/2 fz: without it
        # the optimum asked up to 5x that at lift-off and touch-down, and the stance foot spun
        # ~0.1 rad per step in MuJoCo (the heading drifted 0.7 rad in 6 s)
        mz = Lm[4, :]
        C.add("foot_yaw_friction", ca.vertcat(opts.mu * half * fz - mz, opts.mu * half * fz + mz), 0.0, np.inf)
        # --- virtual constraints
        y, dy = wm.outputs(st)
        Yd = alpha @ ca.DM(Bz.T)  # (9, N)
        C.add("virtual", y.map(N)(Q) - Yd)
        C.add("virtual_velocity_start", dy(Q[:, 0], Vv[:, 0]) - alpha @ ca.DM(dB[0]) / T)
        if opts.stance_leg_length is not None:  # on y^d, equal to y^a at the nodes (linear in alpha)
            C.add("stance_leg_length", Yd[spec.OUTPUT_NAMES.index("stance_leg_length"), :], *opts.stance_leg_length)
        # --- Table I
        C.add("average_velocity", (Q[0:2, N - 1] - Q[0:2, 0]) / T - P)
        sole, solev = wm.sole(sw)
        mid = (N - 1) // 2
        C.add("clearance", sole(Q[:, mid])[2], opts.clearance_min, np.inf)
        th = wm.toe_heel_z(sw).map(N - 2)(Q[:, 1:N - 1])
        ramp = -opts.liftoff_allowance * np.clip(1.0 - tau[1:N - 1] / opts.liftoff_tau, 0.0, 1.0)
        C.add("swing_above_ground", th, np.repeat(ramp[None, :], 2, 0).reshape(-1, order="F"), np.inf)
        end = sole(Q[:, N - 1])
        C.add("touchdown", ca.vertcat(end[2], end[4]))
        C.add("impact_velocity", solev(Q[:, N - 1], Vv[:, N - 1])[2], *opts.impact_velocity)
        width = -end[1] if st == "left" else end[1]  # p_lf^y - p_rf^y at this impact
        widths.append(width)
        if not symmetric:
            C.add("step_width_each", width, opts.step_width[0], np.inf)
        # --- relabeling reset + impact onto the next domain (its stance = this swing side)
        q_trans = ca.vertcat(Q[0, N - 1] - end[0], Q[1, N - 1] - end[1], Q[2:, N - 1])  # new stance sole at 0
        keep = [i for i in range(22) if i not in reset_indices(st)]
        C.add("relabel_keep", qpost[keep] - q_trans[keep])
        C.add("relabel_springs_rest", qpost[list(reset_indices(st)[:2])])
        # (the rods at qpost are closed by the next domain's achilles_closed: qpost is its first node;
        # stating it here too made the equalities linearly dependent and the multipliers blow up)
        C.add("impact", wm.impact(sw)(qpost, Vv[:, N - 1], vplus, Lam) / 10.0)
        # the impact impulse on the new stance sole obeys the same contact limits as the stance forces
        # (unilateral, friction cone, eq. 4); without this the optimum landed the swing foot moving
        # 2.8-4.6 m/s sideways and let the plastic impact absorb it (in MuJoCo: a 5-13 cm slide)
        C.add("impact_unilateral", Lam[2], 0.0, np.inf)
        C.add("impact_friction_cone", opts.mu ** 2 * Lam[2] ** 2 - Lam[0] ** 2 - Lam[1] ** 2, 0.0, np.inf)
        C.add("impact_foot_moment", ca.vertcat(cop * Lam[2] - Lam[3], cop * Lam[2] + Lam[3]), 0.0, np.inf)
        C.add("impact_yaw_friction", ca.vertcat(opts.mu * half * Lam[2] - Lam[4], opts.mu * half * Lam[2] + Lam[4]), 0.0, np.inf)
        # --- cost (trapezoid), joint torques
        gear = ca.DM(wm.tree.gear)
        w = np.full(N, h)
        w[0] = w[-1] = h / 2
        cost = cost + opts.c_dda * ca.sumsqr(A[:, 2:] - 2 * A[:, 1:-1] + A[:, :-2])
        for k in range(N):
            uj = gear * U[:, k]
            phi = Q[3:6, k]
            cost = cost + w[k] * (opts.c_u * ca.sumsqr(uj) + ca.dot(ca.DM(opts.c_phi), phi ** 2))
    # --- step width (Table I) on the cycle's mean width; each impact >= the lower bound.
    # Per two-step cycle a foot moves by the difference of the two impacts' widths, and the
    # pelvis by 2 vy T, so Table I's (0.14, 0.35) on every impact admits |vy| <= 0.26 m/s
    # only; on the mean it admits the paper's vy = +-0.4 m/s. For vy = 0 the two agree.
    C.add("step_width_mean", sum(widths) / len(widths), *opts.step_width)
    # --- periodicity
    Rm = ca.DM(mirror_q22())
    for d in range(len(domains)):
        cur = D[d]
        nxt = D[(d + 1) % len(domains)]
        q_next0, v_next0 = cur["qpost"], cur["vplus"]
        if symmetric:
            q_next0, v_next0 = Rm @ q_next0, Rm @ v_next0
        C.add("periodicity_q", nxt["Q"][:, 0] - q_next0)
        C.add("periodicity_v", nxt["V"][:, 0] - v_next0)
    nlp = {"x": V.vector(), "p": P, "f": cost, "g": ca.vertcat(*C.g)}
    return Problem(nlp=nlp, vars=V, cons=C, domains=domains, opts=opts)


def _diff_matrix(degree: int = 6) -> np.ndarray:
    """(degree, degree + 1) matrix mapping Bézier coefficients to those of the derivative."""
    Dm = np.zeros((degree, degree + 1))
    for k in range(degree):
        Dm[k, k], Dm[k, k + 1] = -degree, degree
    return Dm
