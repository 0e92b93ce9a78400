"""The walking controller of the paper's Sec. IV as pure JAX functions.

    controller = WalkingController(nominal, step_time=lib.step_time)
    state = controller.init(params, obs)
    motor_ctrl, state, info = controller.step(params, state, obs, lib)

`params` (Params) holds everything a robot of a batch may differ in: output PD
gains, the commanded velocity, the regulator gains and the torque limits
(vmappable pytree). The nominal model (NominalModel: tree constants) and the
control period are static. `obs` (Obs) is what the controller measures.

One control step:
 1. Step machine: phase tau = (t - t_impact) / T; an impact is declared when the
    swing sole comes within `impact_height` of the stance sole's height after
    tau >= `impact_tau_min` (mid-step), or at tau >= `tau_max` (time fallback).
    At an impact the legs swap, t_impact = t, and the step average of the pelvis
    velocity v^a ("the average velocity of the previous step") becomes v_bar_{k-1}.
    (The authors' released code averages v~ = v_bar + v^a - v* instead; that makes
    v_bar an integrator of mean(v^a - v*), which drifts whenever a step ends early:
    measured here, v_bar_y drifted to 0.5-0.7 m/s while the actual step velocity
    stayed near 0.) v_bar_{k-1} selects the gait parameters
    (bilinear interpolation in the library) for the next step.
    Command filter (not in the paper, which does not say how a joystick command reaches the
    controller): v^d, the command the foot placement and the regulator use, follows Params.command
    through a slew-rate limit, |dv^d/dt| <= command_rate per axis (CtrlState.command; it starts at
    the first step's command; command_rate 0 = off, v^d = command). A constant command passes unchanged.
 2. Velocities in the stance-sole yaw frame (the library's frame): v^a the pelvis
    velocity, p^a the pelvis position relative to the stance sole; the current
    step velocity v~ = v_bar_{k-1} + (v^a - v*(tau)) (Sec. IV-B).
 3. Foot placement (Sec. IV-B): Delta = K~p (v~ - v^d) + K~d (v~ - v_bar_{k-1}),
    applied to the nominal swing-foot position computed from the desired outputs:
        px = -L sin(lp + pitch_b^d), py = L sin(lr + roll_b^d), pz = sqrt(L^2 - px^2 - py^2)
        L' = |(px + Dx, py + Dy, pz)|, lp' = asin(-(px + Dx)/L') - pitch_b^d,
        lr' = asin((py + Dy)/L') - roll_b^d
    on the swing leg length (output 4), leg pitch (5) and hip roll (6). In this
    model a positive hip roll and a negative leg pitch move the foot to +y and +x
    (measured: d sole_y/d hip_roll = +0.95 m/rad on both legs). The paper does not
    say how Delta enters at the start of a step; the offset is blended in with
    s(tau) = 1 - (1 - tau)^4 (a Bezier [0, 1, 1, 1, 1], as in the authors' released
    code) so that y^d is continuous through the impact; `fp_limit` bounds |Delta|.
    Reduced-model correction (ours, not the paper's; Params.fp_model w, 0 = off by default): per axis
    Delta = (1 - w) Delta_paper + w Delta_LIP, Delta_LIP = reduced_model_offset, the foot offset relative to the
    gait's own placement after which the linear inverted pendulum's velocity deviation from the gait at the end
    of the next step is dv_T + gain (v^d - v_bar_{k-1} - dv_T), dv_T the deviation predicted at touch-down
    (gain 1: deadbeat; zero without a deviation, so the nominal gait is unchanged); then |Delta| <= fp_limit and the swing foot
    moves inward by at most fp_inward_limit (no leg crossing). With fp_model_speed (v_lo, v_hi), v_lo < v_hi, w ramps
    linearly from 0 at |v^d_x| <= v_lo to its value at |v^d_x| >= v_hi (the filtered command's forward speed): the
    paper's regulator alone at low speed, where it rejects pushes better, the blend at the grid's fast edge, where
    the paper's regulator lets a lateral step-to-step mode grow (docs/results.md, "Walking the grid's fast edge").
    Gait selection limit (ours; Params.gait_select_limit L, 0 = off): v_bar_{k-1} is clipped to v^d +- L before it
    selects the gait (and before v~ and Delta use it), whenever the two differ by more than L: after a push, so that
    the next step does not run a gait made for the pushed step's speed (docs/results.md, "Heavy plants"), and at a
    start from another speed (the lab starts at the command).
 4. Outputs: y = y^a(q) - y^d(tau), dy = Jy qd - dy^d/dtau / T.
 5. Feedforward (eq. 17-20): qdd^d = the library's qdd*(tau) with the floating-base
    x, y accelerations regulated (Sec. IV-B):
        qdd^d_xy = qdd*_xy - [k_p (p^a - p*) + k_v (v~ - v^d) + k_i I],  I <- gamma I + dt (v~ - v^d)
    plus, with command_ff (ours; default (1, 0)), the filtered command's rate command_ff * dv^d/dt
    (zero for a constant command).
    NOTE the sign: the paper prints "+" for all three terms; with + the k_v term
    would accelerate a robot that is already too fast. The authors' released code
    subtracts the terms (negative feedback); we follow it. Constraints: stance sole
    (5), achilles rods (2), springs of both legs at their current deflection (4).
 6. PD (eq. 21): u = u_ff - (dy/dq_m)^+ (K_p y + K_d dy), with dy/dq_m the output
    Jacobian w.r.t. the motor joints on the stance manifold (stance sole flat,
    rods closed, springs held), by default in the decoupled form of the authors'
    released code (Params.pd_coupling = 0): the pelvis roll and pitch rows keep
    only their stance hip roll / hip pitch entries (about -1 and +1) and the swing
    foot pitch row only its swing foot entry; the other six rows depend on their
    own leg's motors only and are the same in both forms. By default the stance foot is passive for the PD
    (paper Sec. III-A: "we leave the stance foot passive"), so dy/dq_m is the square
    (9, 9) matrix of the other nine motors; with stance_foot_pd = 1 it is (9, 10)
    and (.)^+ the minimum-norm inverse. Both cases are one solve:
    tau = -W^1/2 pinv(dy/dq_m W^1/2) e, W = diag(1, .., w, .., 1) with w = stance_foot_pd at the
    stance foot motor (w = 0: the foot column drops out and the rest is the square solve; one
    QR instead of an LU and a QR). Joint-side torques, divided by the gears for motor torque
    (as in the authors' released code).
 7. Saturation at the motor limits; the stance foot motor also at the foot-moment
    limit of eq. 4, (l/2) lambda_z (foot_moment_cap; the authors' code does the same).
    Heel-side cap (ours; Params.foot_moment_cap_heel c_h, 0 = off by default): the toe-up stance foot
    torque (motor +, centre of pressure toward the heel) is bounded by c_h (l/2) lambda_z instead. Eq. 4's
    bound is symmetric about the ankle, but the ankle sits 0.05 m ahead of the heel and 0.09 m behind the toe:
    0.7 (l/2) = 0.049 m is 98 % of the heel's lever and 54 % of the toe's, and after a push from behind the
    capped torque spins the new stance foot about its heel (docs/results.md, "Pushes from behind").
    With Params.foot_moment_cap_heel_fast c_f (0 = off; only with c_h > 0 and the step rate on) the heel-side bound
    moves from c_h toward c_f as the step rate rises, so that, with step_rate_backward 1 (`robust_push`), it is
    soft only while an error drives the robot backward.
 8. Options against model mismatch (ours, not the paper's; off by default, so the paper preset is unchanged):
    * Torque-scale estimate theta (ff_adapt_gain > 0): u_ff <- theta u_ff, and the stance foot cap of 7 also
      scaled by theta (lambda_z is the nominal model's). Derivation: a plant whose rigid-body torques are s x the
      model's (mass_scale s) and whose motors are k x stronger (motor_scale k) needs theta* = s / k; with the
      motion tracked (qdd ~ qdd^d), k (theta u_ff + u_pd) = s u_ff, so the PD torque is u_pd = (theta* - theta) u_ff
      and its projection r = <u_pd, u_ff> / (|u_ff|^2 + 1 N^2 m^2), clipped to [-1, 1], measures theta* - theta.
      theta <- clip(theta + dt (ff_adapt_gain (r - ff_adapt_ref) - ff_adapt_leak (theta - 1)), ff_adapt_min,
      ff_adapt_max), held while a motor of the projection saturates. On the nominal plant r is not 0 at theta 1
      (the PD's steady share on the springy stance leg): ff_adapt_ref, that share, makes theta read 1 there.
      The projection uses the stance leg's hip pitch and knee (joint side), which carry the weight: the stance
      hip roll's feedforward also moves with the lateral state and would bias r. No accelerations are differentiated, so sensing delay and qvel noise enter only through
      the PD torque, averaged over 1 / ff_adapt_gain seconds.
      With ff_adapt_pd w > 0 the PD torque is scaled by (1 + w (theta - 1)) too: a plant that needs theta* x the model's
      torque also needs theta* x the PD torque for the same output dynamics, so the gains keep their meaning
      (w 1). The fixed point is unchanged: the plant gets k theta (u_ff + u_pd) = s u_ff, so u_pd = 0 at theta = s / k,
      and r, taken on the unscaled PD torque, keeps its sign.
    * Output integral (out_ki > 0): e = K_p y + K_d dy + clip(out_ki I, +-out_int_limit), I <- (1 - dt
      out_int_leak) I + dt y, |out_ki I| <= out_int_limit (clamp), held while a motor of the PD (all but the stance
      foot) saturates, and mirrored at an impact (mirror.OUTPUT_SIGN), since the outputs' roles swap legs.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..gaitlib.library import clip_phase
from ..interface import CONTROL_DT, Obs
from ..model import mirror, spec
from . import inverse_dynamics as idyn
from .nominal import NominalModel, _cross, select

#: Paper eq. 21, hardware gains, in spec.OUTPUT_NAMES order.
PAPER_KP = (900.0, 500.0, 300.0, 250.0, 200.0, 200.0, 200.0, 200.0, 25.0)
PAPER_KD = (12.0, 6.0, 4.0, 6.0, 5.0, 6.0, 4.0, 4.0, 2.0)
#: Paper Sec. IV-B, floating-base acceleration regulator (x, y).
PAPER_ACC_KP = (1.25, 1.90)
PAPER_ACC_KV = (0.80, 0.60)
PAPER_ACC_KI = (1.90, 0.0)
PAPER_DECAY = 0.9995
#: Foot-placement PD gains K~p, K~d [s] (x, y): the paper gives no values; ours, chosen by batched MJX search
# over the eight scenarios. The lateral derivative gain decides survival; (K~p,y, K~d,y) (0.10, 0.20) damps the
# lateral six-step mode best (docs/results.md, "Walking").
FP_KP = (0.10, 0.10)
FP_KD = (0.15, 0.20)
#: Touch-down: the swing foot's lowest point at or below the stance foot's lowest point plus this [m] (the
# paper gives no rule). With 0.01 m the step ended with the swing foot still ~1 cm in the air, both feet left
# the ground for 10-20 ms and the new stance foot landed on its heel and rolled (docs/results.md, "Walking").
IMPACT_HEIGHT = 0.0
#: Stance-foot torque bound as a fraction of eq. 4's limit (l/2) lambda_z [-] (the paper's controller gives no
# bound; the gaits keep |M_y| <= 0.5 (l/2) F_z at the nodes). 1.0 let the stance foot roll onto its toe or heel
# at 1.0 m/s; 0.1 (nearly passive) falls within 20 s (docs/results.md, "Robustness").
FOOT_MOMENT_CAP = 0.7
#: Slew-rate limit of the commanded velocity v^d [m/s^2] (x, y); 0 = off. The paper is silent on command
# shaping. x: 0.25 m/s^2 = 0.1 m/s per 0.4 s step, the library's grid spacing (unfiltered, the joystick schedule
# fell); y: 0.125, because a faster y ramp excites the lateral step-to-step mode. Constant commands pass unchanged
# (docs/results.md, "Walking").
COMMAND_RATE = (0.25, 0.125)
#: Feed-forward of the command filter's rate into the base acceleration target (x, y) [-]; 0 = off (ours, not
# the paper's). It acts only while a command changes: without it the x integral (k_i,x 1.9) winds up while the
# robot lags a ramp and overshoots after it; in y it made the lateral error grow, so y is off
# (docs/results.md, "Walking").
COMMAND_FF = (1.0, 0.0)
#: Eq. 21's dy/dq_m (Params.pd_coupling) [-]: 0.0 the decoupled form of the authors' released code, 1.0 the
# full stance-manifold Jacobian. With 1.0 the PD of the pelvis and of the swing leg pitch reaches the light swing
# foot motor through the foot-pitch row and the foot lands tilted; with 0.0 all eight scenarios walk with the
# paper's gains (docs/results.md, "Walking").
PD_COUPLING = 0.0
#: Phase window in which the torque-scale estimate (Params.ff_adapt_gain) learns: mid-stance only, away from the
# impact's transient PD and the push-off.
ADAPT_TAU = (0.25, 0.85)
#: Reduced-model foot placement (Params.fp_model; ours, not the paper's): off by default (blend weight 0).
FP_MODEL = (0.0, 0.0)
FP_MODEL_GAIN = (1.0, 1.0)
#: (v_lo, v_hi) of the blend's speed ramp (Params.fp_model_speed) [m/s]; (0, 0): no ramp, w everywhere.
FP_MODEL_SPEED = (0.0, 0.0)
#: Largest inward shift of the swing foot from the gait's own placement [m] (no leg crossing); 1.0 never binds
#: while fp_limit <= 1.0.
FP_INWARD_LIMIT = 1.0
G = 9.81


def _pytree(cls):
    """Frozen dataclass whose fields are all pytree leaves (children), in field order.

    Registered with jax.tree_util.register_dataclass, whose flattening runs in C++: a jitted step
    flattens Params, CtrlState and Obs on every call, which with Python flatten functions was
    ~10 us of the one-robot step's dispatch (benchmarks/control_step.py)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])
    cls.replace = lambda self, **kw: dataclasses.replace(self, **kw)
    return cls


#: Element names of Params' vector fields (sweep axes such as `controller.kp[pelvis_roll]`).
ELEMENT_NAMES = {"kp": spec.OUTPUT_NAMES, "kd": spec.OUTPUT_NAMES, "torque_limit": spec.ACTUATOR_NAMES,
                 **{f: ("x", "y") for f in ("fp_kp", "fp_kd", "fp_ki", "fp_int_limit", "fp_limit", "acc_kp", "acc_kv",
                                            "acc_ki", "command_rate", "command_ff", "step_rate_weight",
                                            "gait_select_limit")}}
ELEMENT_NAMES.update({"out_ki": spec.OUTPUT_NAMES, **{f: ("x", "y") for f in ("fp_model", "fp_model_gain")},
                      "fp_model_speed": ("lo", "hi")})


@_pytree
class Params:
    """Per-robot gains and command (all arrays; vmappable).

    kp, kd: (9,) output PD gains, eq. 21 [N m per output unit, N m s per output unit], joint side
    command: (2,) commanded step velocity v^d (x, y) in the stance-sole yaw frame [m/s]
    fp_kp, fp_kd: (2,) foot-placement PD gains K~p, K~d [s]
    fp_ki: (2,) foot-placement integral gain [-]: Delta_paper += fp_ki * v_int (CtrlState.v_int, the leaky
        integral of v~ - v^d that the acceleration regulator uses, decay acc_decay), so that a steady velocity
        error moves the foot until it is gone; 0 (default): off
    fp_int_limit: (2,) anti-windup bound on that term, |fp_ki v_int| <= fp_int_limit [m]; default 1.0 (never binds)
    fp_limit: (2,) bound on |Delta| [m]
    acc_kp: (2,) [1/s^2], acc_kv: (2,) [1/s], acc_ki: (2,) [1/s^2]: acceleration regulator
    acc_decay: () integral decay gamma per control step
    torque_limit: (10,) motor torque limits [N m] (motor side)
    impact_height: () height of the swing foot's lowest point above the stance foot's that counts as touch-down [m]
    impact_tau_min: () earliest phase at which touch-down is accepted
    tau_max: () phase at which the step ends in any case (time fallback)
    command_rate: (2,) slew-rate limit on the command [m/s^2]: the v^d the controller uses moves toward
        `command` by at most command_rate * dt per control step (x, y); 0: off (v^d = command)
    stance_foot_pd: () 1.0: the PD of eq. 21 also drives the stance foot motor; 0.0 (default): the
        stance foot is left to the feedforward ("we leave the stance foot passive", Sec. III-A), and
        the PD uses the square (9, 9) Jacobian of the other nine motors; values between weight the
        stance foot's share of the minimum-norm solve. Only with pd_coupling > 0: in the decoupled form
        no output row has a stance foot entry, so the stance foot gets no PD torque either way
    command_ff: (2,) feed-forward of the command filter's rate into the base x, y acceleration target
        (Sec. IV-B's regulator): a_xy += command_ff * dv^d/dt; 0: off; default COMMAND_FF (1, 0). Ours, not
        the paper's; a constant command is unaffected.
    pd_coupling: () c in [0, 1], which dy/dq_m eq. 21 inverts. 1.0: the full output Jacobian on the stance
        manifold (every output on every motor it moves with the base eliminated). 0.0: the decoupled form of
        the authors' released code (cassie_controllers, J_yaRightStance): rows 2-7 as before (they depend on
        their own leg's motors only), but the pelvis roll and pitch rows keep only their stance hip roll and
        hip pitch entries and the swing foot pitch row only its swing foot entry, so the pelvis and leg PD
        put no torque on the light swing foot. Values between scale the dropped entries.
    foot_moment_cap: () c in (0, 1]: the stance foot motor torque is bounded by the fraction c of the
        foot-moment limit of eq. 4, |tau| <= c (l/2) lambda_z, with lambda_z the feedforward's normal
        force (1.0: eq. 4 as printed); 0.0: off
    ff_adapt_gain: () rate of the feedforward's torque-scale estimate theta (step 8) [1/s]; 0: off (theta = 1)
    ff_adapt_leak: () pull of theta back to 1 [1/s]; ff_adapt_min, ff_adapt_max: () bounds of theta [-]
    ff_adapt_ref: () the projection r that theta holds (it learns from r - ff_adapt_ref): the nominal plant's own
        steady PD share at theta 1 (negative: the springy stance leg), so that theta reads 1 there [-]; 0: off
    ff_adapt_pd: () w in [0, 1]: the PD torque is scaled by (1 + w (theta - 1)) too, so that the output gains keep
        their value on a plant that needs theta x the model's torque; 0 (default): only the feedforward is scaled
    out_ki: (9,) integral gains on the outputs y [N m per output unit s] (joint side, like kp); all 0: off
    out_int_leak: () leak of the output integral [1/s]; out_int_limit: () bound on |out_ki I| per output [N m]
    fp_model: (2,) w in [0, 1] per axis: foot-placement offset Delta = (1 - w) Delta_paper + w Delta_LIP
        (reduced_model_offset); 0 (default): the paper's regulator alone
    fp_model_gain: (2,) k: fraction of the predicted end-of-next-step velocity error that Delta_LIP removes
        (1: deadbeat, 0: keeps the error)
    fp_model_height: () LIP height z0 [m]; 0 (default): the measured pelvis height above the stance sole
    fp_model_speed: (2,) (v_lo, v_hi) [m/s]: fp_model ramps from 0 at |v^d_x| <= v_lo to its value at |v^d_x| >= v_hi;
        v_hi <= v_lo (default (0, 0)): no ramp
    fp_inward_limit: () largest shift of the swing foot toward the stance foot [m] (no leg crossing), applied
        after fp_limit; default 1.0 (never binds)
    foot_moment_cap_heel: () c_h in [0, 1]: the toe-up stance foot torque (motor +, the centre of pressure
        toward the heel) is bounded by c_h (l/2) lambda_z (theta-scaled like foot_moment_cap); 0 (default): off,
        both directions bounded by foot_moment_cap
    step_rate_gain: () k_r [s/m]: the phase runs at rate r = 1 + clip(k_r max(|v~ - v^d| - step_rate_dead, 0),
        0, step_rate_max - 1) per nominal step time (a large velocity error ends the step early); 0 (default): off
    step_rate_dead: () dead band of |v~ - v^d| [m/s]; step_rate_max: () largest phase rate [-]
    step_rate_weight: (2,) w (x, y): the error the step rate reacts to is |w * (v~ - v^d)| (per axis);
        default (1, 1): the 2-norm; (1, 0): sagittal only
    step_rate_backward: () b in [0, 1]: a forward sagittal error (v~_x > v^d_x) counts (1 - b) times, a
        backward one fully; 0 (default): both fully; 1: only a backward error ends the step early
    gait_select_limit: (2,) L (x, y) [m/s]: the step velocity that selects the gait (and that v~ and the foot
        placement refer to) is v_bar_{k-1} clipped to v^d +- L; 0 (default): off, v_bar_{k-1} as in the paper
    foot_moment_cap_heel_fast: () c_f in [0, 1]: the heel-side cap is c_h + (c_f - c_h) (rho - 1) / (step_rate_max - 1),
        rho the phase rate (c_f at the fastest phase); only with foot_moment_cap_heel c_h > 0 and step_rate_gain > 0;
        0 (default): off, c_h always
    """

    kp: jax.Array = dataclasses.field(metadata={"range": (0, 100000.0), "unit": "N m per output unit"})
    kd: jax.Array = dataclasses.field(metadata={"range": (0, 10000.0), "unit": "N m s per output unit"})
    command: jax.Array = dataclasses.field(metadata={"axis": False})  # set from Obs.command
    fp_kp: jax.Array = dataclasses.field(metadata={"range": (0, 5), "unit": "s"})
    fp_kd: jax.Array = dataclasses.field(metadata={"range": (0, 5), "unit": "s"})
    fp_ki: jax.Array = dataclasses.field(metadata={"range": (0, 5), "unit": "-"})
    fp_int_limit: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "m"})
    fp_limit: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "m"})
    acc_kp: jax.Array = dataclasses.field(metadata={"range": (0, 100), "unit": "1/s^2"})
    acc_kv: jax.Array = dataclasses.field(metadata={"range": (0, 100), "unit": "1/s"})
    acc_ki: jax.Array = dataclasses.field(metadata={"range": (0, 100), "unit": "1/s^2"})
    acc_decay: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    torque_limit: jax.Array = dataclasses.field(metadata={"range": (0, 1000), "unit": "N m"})
    impact_height: jax.Array = dataclasses.field(metadata={"range": (-0.1, 0.2), "unit": "m"})
    impact_tau_min: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    tau_max: jax.Array = dataclasses.field(metadata={"range": (0.01, 3), "unit": "-"})
    stance_foot_pd: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    pd_coupling: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    foot_moment_cap: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    command_rate: jax.Array = dataclasses.field(metadata={"range": (0, 10), "unit": "m/s^2"})
    command_ff: jax.Array = dataclasses.field(metadata={"range": (0, 10), "unit": "-"})
    ff_adapt_gain: jax.Array = dataclasses.field(metadata={"range": (0, 100), "unit": "1/s"})
    ff_adapt_leak: jax.Array = dataclasses.field(metadata={"range": (0, 100), "unit": "1/s"})
    ff_adapt_min: jax.Array = dataclasses.field(metadata={"range": (0.1, 1), "unit": "-"})
    ff_adapt_max: jax.Array = dataclasses.field(metadata={"range": (1, 10), "unit": "-"})
    ff_adapt_ref: jax.Array = dataclasses.field(metadata={"range": (-1, 1), "unit": "-"})
    ff_adapt_pd: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    out_ki: jax.Array = dataclasses.field(metadata={"range": (0, 100000.0), "unit": "N m per output unit s"})
    out_int_leak: jax.Array = dataclasses.field(metadata={"range": (0, 100), "unit": "1/s"})
    out_int_limit: jax.Array = dataclasses.field(metadata={"range": (0, 1000), "unit": "N m"})
    fp_model: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    fp_model_gain: jax.Array = dataclasses.field(metadata={"range": (0, 2), "unit": "-"})
    fp_model_height: jax.Array = dataclasses.field(metadata={"range": (0, 2), "unit": "m"})
    fp_model_speed: jax.Array = dataclasses.field(metadata={"range": (0, 2), "unit": "m/s"})
    fp_inward_limit: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "m"})
    foot_moment_cap_heel: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    step_rate_gain: jax.Array = dataclasses.field(metadata={"range": (0, 10), "unit": "s/m"})
    step_rate_dead: jax.Array = dataclasses.field(metadata={"range": (0, 2), "unit": "m/s"})
    step_rate_max: jax.Array = dataclasses.field(metadata={"range": (1, 3), "unit": "-"})
    step_rate_weight: jax.Array = dataclasses.field(metadata={"range": (0, 10), "unit": "-"})
    step_rate_backward: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})
    gait_select_limit: jax.Array = dataclasses.field(metadata={"range": (0, 2), "unit": "m/s"})
    foot_moment_cap_heel_fast: jax.Array = dataclasses.field(metadata={"range": (0, 1), "unit": "-"})

    @classmethod
    def default(cls, nominal: NominalModel, command=(0.0, 0.0), dtype=jnp.float32) -> "Params":
        a = lambda x: jnp.asarray(np.asarray(x, float), dtype)  # noqa: E731
        return cls(kp=a(PAPER_KP), kd=a(PAPER_KD), command=a(command), fp_kp=a(FP_KP), fp_kd=a(FP_KD),
                   fp_ki=a((0.0, 0.0)), fp_int_limit=a((1.0, 1.0)), fp_limit=a((0.3, 0.3)), acc_kp=a(PAPER_ACC_KP),
                   acc_kv=a(PAPER_ACC_KV),
                   acc_ki=a(PAPER_ACC_KI), acc_decay=a(PAPER_DECAY), torque_limit=a(nominal.ctrl_limit),
                   impact_height=a(IMPACT_HEIGHT), impact_tau_min=a(0.5), tau_max=a(1.0),
                   stance_foot_pd=a(0.0), pd_coupling=a(PD_COUPLING), foot_moment_cap=a(FOOT_MOMENT_CAP),
                   command_rate=a(COMMAND_RATE), command_ff=a(COMMAND_FF),
                   ff_adapt_gain=a(0.0), ff_adapt_leak=a(0.0), ff_adapt_min=a(0.7), ff_adapt_max=a(1.4),
                   ff_adapt_ref=a(0.0), ff_adapt_pd=a(0.0),
                   out_ki=a(np.zeros(spec.N_OUTPUTS)), out_int_leak=a(0.0), out_int_limit=a(0.0),
                   fp_model=a(FP_MODEL), fp_model_gain=a(FP_MODEL_GAIN), fp_model_height=a(0.0),
                   fp_model_speed=a(FP_MODEL_SPEED),
                   fp_inward_limit=a(FP_INWARD_LIMIT), foot_moment_cap_heel=a(0.0),
                   step_rate_gain=a(0.0), step_rate_dead=a(0.1), step_rate_max=a(2.0),
                   step_rate_weight=a((1.0, 1.0)), step_rate_backward=a(0.0),
                   gait_select_limit=a((0.0, 0.0)), foot_moment_cap_heel_fast=a(0.0))


#: Named parameter sets: preset -> {Params field: value} applied over Params.default. 'paper': the
#: paper's printed gains with this controller's own choices where the paper gives none (the default).
PRESETS: dict[str, dict[str, object]] = {
    "paper": {},
    # tuned for robustness (`hzd tune`); provenance in PRESET_SOURCES, measurements in docs/results.md
    "robust_cpu": {"controller.kp_scale": 1.4680, "controller.kd_scale": 2.7506,
                   "controller.fp_kp[y]": 0.0958, "controller.fp_kd[y]": 0.2053},
}
# beyond the paper: robust_cpu's gains with the online torque-scale estimate of the feedforward (referenced to
# the nominal plant's PD share, so that it reads 1 there) and a faster lateral command filter
PRESETS["robust"] = {**PRESETS["robust_cpu"], "controller.ff_adapt_gain": 4.0, "controller.ff_adapt_ref": -0.015,
                     "controller.command_rate[y]": 0.2}
# robust plus the push options (heel-side foot cap, step rate on the backward sagittal error only) and, from
# 1.0 to 1.2 m/s, the reduced model's lateral foot placement blended in (the grid's fast edge)
PRESETS["robust_push"] = {**PRESETS["robust"], "controller.foot_moment_cap_heel": 0.4, "controller.step_rate_gain": 1.5,
                          "controller.step_rate_max": 2.5, "controller.step_rate_weight[y]": 0.0,
                          "controller.step_rate_backward": 1.0, "controller.fp_model[y]": 0.5,
                          "controller.fp_model_speed[lo]": 1.0, "controller.fp_model_speed[hi]": 1.2}
# robust_push plus the options against heavy and weak plants: the PD torque scaled by the torque-scale estimate too,
# the sagittal gait selection held within 0.3 m/s of the command after a push, and K_d x 1.3
PRESETS["robust_mismatch"] = {**PRESETS["robust_push"], "controller.ff_adapt_pd": 1.0,
                              "controller.gait_select_limit[x]": 0.3, "controller.kd_scale": 3.5758}
#: Where each tuned preset comes from: the command, config and code version that produced it.
PRESET_SOURCES: dict[str, dict[str, str]] = {
    "robust_cpu": {"command": "hzd tune configs/tune_robust_cpu.yaml --out runs/tune_robust_cpu && "
                              "hzd tune configs/tune_robust_cpu_stage2.yaml --out runs/tune_robust_cpu2",
                   "config": "configs/tune_robust_cpu_stage2.yaml", "code_version": "4d90442 (stage 1), a2ff396 (stage 2)",
                   "iteration": "stage 2, iteration 4 of 8 (best validation)",
                   "results": "docs/results.md#gain-tuning-hzd-tune"},
    "robust": {"command": "robust_cpu's values plus controller.ff_adapt_gain 4.0 (the mechanism that helped, issue 25), "
                          "controller.ff_adapt_ref -0.015 and controller.command_rate[y] 0.2 (chosen by the eight "
                          "scenarios' tracking in MJX, hzd walk --scenario all)",
               "config": "configs/walk_envelope_cpu.yaml (compared with hzd compare against paper and robust_cpu)",
               "code_version": "441256b (ff_adapt_gain), 35d0deb (ff_adapt_ref, command_rate[y])", "iteration": "-",
               "results": "docs/results.md#beyond-the-paper-what-each-mechanism-changed"},
    "robust_push": {"command": "robust's values plus the push options chosen on configs/walk_push_cpu.yaml (issue 25; "
                               "step rate gain 1 -> 1.5 and max 2 -> 2.5: 81 -> 85/96, none lost), and the lateral "
                               "reduced-model blend 0.5 ramped in over 1.0-1.2 m/s chosen on the grid's fast edge "
                               "(hzd gaits certify, 171 gaits x 20 s: 152 -> 165/171 within 0.05 m/s)",
                    "config": "configs/walk_push_cpu.yaml, configs/walk_envelope_cpu.yaml (hzd compare against robust), "
                              "configs/walk_push_fast_cpu.yaml",
                    "code_version": "d830042 (options), b03610c (robust), 2be4462 (gain, max), f534bb9 (fp_model_speed), "
                                    "b4cc942 (the ramp 1.0-1.2)", "iteration": "-",
                    "results": "docs/results.md#walking-the-grids-fast-edge"},
    "robust_mismatch": {"command": "robust_push's values plus controller.ff_adapt_pd 1.0 (configs/walk_robustness_heavy_cpu.yaml: "
                                   "30 -> 45/48, none lost), controller.gait_select_limit[x] 0.3 (configs/walk_push_cpu.yaml: "
                                   "85 -> 87/96 alone) and controller.kd_scale 2.7506 -> 3.5758 (x 1.3: with both options "
                                   "walk_robustness.yaml at vx <= 0.9 kept 96 % of its draws with K_d x 1.15-1.3 and 73 % "
                                   "with x 0.7-0.85; push cut 84 -> 90/96)",
                        "config": "configs/walk_robustness_heavy_cpu.yaml, configs/walk_push_cpu.yaml (hzd compare against "
                                  "robust_push), configs/walk_robustness.yaml (the K_d scale; GPU)",
                        "code_version": "89d4f3c (options and preset)", "iteration": "-",
                        "results": "docs/results.md#heavy-plants-the-pd-scaled-by-the-estimate"},
}


@_pytree
class CtrlState:
    """Controller memory (the step machine and the regulators' integrators).

    stance_right: () bool, the stance leg
    t_impact: () time of the last impact [s]
    v_last: (2,) v_bar_{k-1}, average pelvis velocity v^a of the previous step [m/s]
    v_sum: (2,) sum of v^a over the current step [m/s]; n_samples: () its count
    v_int: (2,) decayed integral of (v~ - v^d) [m]
    n_steps: () int32 impacts so far
    command: (2,) v^d in use: the command after the slew-rate limit (Params.command_rate) [m/s]; the
        filter starts from the command of the first step (n_samples = 0 marks a fresh state)
    ff_scale: () theta, the online estimate of the feedforward's torque scale (1 = the nominal model's)
    out_int: (9,) leaky integral of the output errors y for Params.out_ki [output unit s]
    """

    stance_right: jax.Array
    t_impact: jax.Array
    v_last: jax.Array
    v_sum: jax.Array
    n_samples: jax.Array
    v_int: jax.Array
    n_steps: jax.Array
    command: jax.Array
    ff_scale: jax.Array
    out_int: jax.Array


@_pytree
class Info:
    """Per-step diagnostics (all float32 unless noted).

    tau: () phase; stance_right: () bool; impact: () bool (an impact this step)
    y, dy: (9,) output errors [rad or m], [/s]; ya, yd: (9,) actual and desired outputs
    u_ff, u: (10,) feedforward and total motor torque before saturation [N m]
    lam: (11,) constraint wrench of the feedforward [N, N m]
    v_a: (2,) pelvis velocity in the stance-sole yaw frame [m/s]
    v_tilde, v_last, delta: (2,) current step velocity, previous step's average [m/s],
    foot-placement offset [m]; clamped: () bool, v_last outside the library grid
    ff_scale: () theta used this step (CtrlState.ff_scale)
    """

    tau: jax.Array
    stance_right: jax.Array
    impact: jax.Array
    y: jax.Array
    dy: jax.Array
    ya: jax.Array
    yd: jax.Array
    u_ff: jax.Array
    u: jax.Array
    lam: jax.Array
    v_a: jax.Array
    v_tilde: jax.Array
    v_last: jax.Array
    delta: jax.Array
    clamped: jax.Array
    ff_scale: jax.Array


def _rot2(yaw):
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([jnp.stack([c, -s]), jnp.stack([s, c])])


class WalkingController:
    """Sec. IV controller for one nominal model (static); init/step are pure and jittable."""

    def __init__(self, nominal: NominalModel, step_time: float = 0.4, control_dt: float = CONTROL_DT):
        self.nominal = nominal
        self.step_time = float(step_time)
        self.control_dt = float(control_dt)
        act = np.asarray(spec.ACTUATED_QVEL)
        self.act = act
        self.other = np.array([i for i in range(nominal.nv) if i not in set(act.tolist())])
        self.foot_left = spec.ACTUATOR_NAMES.index("left_foot")
        self.foot_right = spec.ACTUATOR_NAMES.index("right_foot")
        self.keep_left = np.array([i for i in range(len(act)) if i != self.foot_left])
        self.keep_right = np.array([i for i in range(len(act)) if i != self.foot_right])
        #: motor indices of the stance leg's hip pitch and knee (left, right stance): the torque-scale estimate's
        self.sagittal_left = np.array([spec.ACTUATOR_NAMES.index(f"left_{j}") for j in ("hip_pitch", "knee")])
        self.sagittal_right = np.array([spec.ACTUATOR_NAMES.index(f"right_{j}") for j in ("hip_pitch", "knee")])
        #: qvel indices of the tarsus joints (left, right), eliminated through the rods' constraints
        self.tarsus = tuple(spec.qvel_index(s, "tarsus") for s in spec.SIDES)
        #: (left stance, right stance) (9, 10) 1/0: the entries of dy/dq_m that pd_coupling = 0 keeps
        self.decoupled_mask = np.stack([self._decoupled_mask(st) for st in spec.SIDES]).astype(np.float32)

    @staticmethod
    def _decoupled_mask(st):
        sw = spec.other(st)
        col = lambda side, j: spec.ACTUATOR_NAMES.index(f"{side}_{j}")  # noqa: E731
        mask = np.ones((spec.N_OUTPUTS, len(spec.ACTUATOR_NAMES)))
        for row, c in ((0, col(st, "hip_roll")), (1, col(st, "hip_pitch")), (8, col(sw, "foot"))):
            mask[row] = 0.0
            mask[row, c] = 1.0
        return mask

    # ------------------------------------------------------------ state
    def init(self, params: Params, obs: Obs, stance_right=False, v_last=None) -> CtrlState:
        """Start a step at obs.time on the given stance leg; v_last selects the first gait (default 0)."""
        dt = params.kp.dtype
        v0 = jnp.zeros(2, dt) if v_last is None else jnp.asarray(v_last, dt)
        return CtrlState(stance_right=jnp.asarray(stance_right, bool), t_impact=jnp.asarray(obs.time, dt),
                         v_last=v0, v_sum=jnp.zeros(2, dt), n_samples=jnp.zeros((), dt),
                         v_int=jnp.zeros(2, dt), n_steps=jnp.zeros((), jnp.int32),
                         command=jnp.asarray(params.command, dt), ff_scale=jnp.ones((), dt),
                         out_int=jnp.zeros(spec.N_OUTPUTS, dt))

    # ------------------------------------------------------------ pieces
    def desired_outputs(self, gait, stance_right, tau, delta):
        """(y^d (9,), dy^d/dtau (9,)) with the foot-placement offset delta (2,) blended in by s(tau)."""

        def yd_of(t):
            a, _, _ = gait.curve("alpha", stance_right, t)
            tc = clip_phase(t)  # tangent 1 at tau = 0 (jnp.clip's depends on how XLA rounds tau there)
            s = 1.0 - (1.0 - tc) ** 4
            return foot_placement(a, s * delta)

        one = jnp.ones_like(tau)
        return jax.jvp(yd_of, (tau,), (one,))

    def step(self, params: Params, state: CtrlState, obs: Obs, lib):
        """(motor ctrl (10,), new state, Info) for one control period."""
        nm = self.nominal
        T = self.step_time
        dtype = obs.qpos.dtype
        t = jnp.asarray(obs.time, dtype)
        qpos, qvel = obs.qpos, obs.qvel
        frames = nm.frames(qpos)  # one forward-kinematics pass for the kinematics and eq. 18's D qdd + H
        kl, kr = nm.kinematics_both(qpos, frames)

        # ---- 1. step machine
        k_now = select(state.stance_right, kr, kl)
        tau_now = (t - state.t_impact) / T
        height = k_now.foot_low_sw - k_now.foot_low_st  # lowest toe/heel point, swing minus stance
        # Phase thresholds are moved half a control period earlier, so that phases on the control grid
        # never sit at a threshold: there XLA may round the same comparison differently in different
        # fusions (measured in MJX: the legs swapped without t_impact being reset, then swapped back
        # 1 ms later). The barrier makes every consumer use one evaluation of `impact`.
        half = 0.5 * self.control_dt / T
        impact = (((tau_now + half >= params.impact_tau_min) & (height <= params.impact_height))
                  | (tau_now + half >= params.tau_max))
        impact = jax.lax.optimization_barrier(impact)
        v_avg = state.v_sum / jnp.maximum(state.n_samples, 1.0)
        stance_right = jnp.where(impact, ~state.stance_right, state.stance_right)
        t_impact = jnp.where(impact, t, state.t_impact)
        v_last = jnp.where(impact, v_avg, state.v_last)
        v_sum = jnp.where(impact, jnp.zeros_like(state.v_sum), state.v_sum)
        n_samples = jnp.where(impact, 0.0, state.n_samples)
        tau = (t - t_impact) / T
        kin = select(stance_right, kr, kl)

        # ---- 2. command filter (slew-rate limit; command_rate 0: off), gait and velocities (stance-sole yaw frame)
        # (the filter starts at the first step's command: n_samples is 0 only before the first step)
        rate = params.command_rate * self.control_dt
        vd_prev = jnp.where(state.n_samples == 0.0, params.command, state.command)
        vd_lim = vd_prev + jnp.clip(params.command - vd_prev, -rate, rate)
        vd = jnp.where(params.command_rate > 0.0, vd_lim, params.command)
        # the step velocity that selects the gait, within gait_select_limit of v^d (0: off, v_last bit for bit)
        sel_lim = params.gait_select_limit
        v_sel = jnp.where(sel_lim > 0.0, jnp.clip(v_last, vd - sel_lim, vd + sel_lim), v_last)
        gait, clamped = lib.interpolate(v_sel[0], v_sel[1])
        Rz = _rot2(kin.sole_st_yaw)
        p_a = Rz.T @ (kin.pelvis[:2] - kin.sole_st[:2])
        v_a = Rz.T @ qvel[:2]
        p_star = gait.curve("p_xy", stance_right, tau)[0]
        v_star = gait.curve("v_xy", stance_right, tau)[0]
        v_tilde = v_sel + (v_a - v_star)

        # ---- 3-4. foot placement and outputs
        v_int = params.acc_decay * state.v_int + self.control_dt * (v_tilde - vd)
        delta_int = jnp.clip(params.fp_ki * v_int, -params.fp_int_limit, params.fp_int_limit)  # anti-windup
        delta_paper = params.fp_kp * (v_tilde - vd) + params.fp_kd * (v_tilde - v_sel) + delta_int
        z0 = jnp.where(params.fp_model_height > 0.0, params.fp_model_height, kin.pelvis[2] - kin.sole_st[2])
        delta_lip = reduced_model_offset(p_a - p_star, v_a - v_star, vd - v_sel, T * (1.0 - tau), T, z0,
                                         params.fp_model_gain)
        lo, hi = params.fp_model_speed[0], params.fp_model_speed[1]
        ramp = jnp.clip((jnp.abs(vd[0]) - lo) / jnp.where(hi > lo, hi - lo, 1.0), 0.0, 1.0)
        w = params.fp_model * jnp.where(hi > lo, ramp, 1.0)
        delta = jnp.where(w > 0.0, (1.0 - w) * delta_paper + w * delta_lip, delta_paper)
        delta = jnp.clip(delta, -params.fp_limit, params.fp_limit)
        # no leg crossing: the swing foot (at -y for a left stance) moves inward by at most fp_inward_limit
        side = jnp.where(stance_right, 1.0, -1.0).astype(dtype)
        delta = delta.at[1].set(side * jnp.maximum(side * delta[1], -params.fp_inward_limit))
        yd, dyd_dtau = self.desired_outputs(gait, stance_right, tau, delta)
        y = kin.y - yd
        # step-time adaptation (step_rate_gain 0: off, rate 1 and t_impact unchanged bit for bit)
        speed_err = step_rate_error(v_tilde - vd, params.step_rate_weight, params.step_rate_backward)
        rate_on = params.step_rate_gain > 0.0
        phase_rate = 1.0 + jnp.clip(params.step_rate_gain * jnp.maximum(speed_err - params.step_rate_dead, 0.0),
                                    0.0, jnp.maximum(params.step_rate_max - 1.0, 0.0))
        dy = kin.Jy @ qvel - jnp.where(rate_on, phase_rate * dyd_dtau, dyd_dtau) / T
        t_impact = jnp.where(rate_on, t_impact - self.control_dt * (phase_rate - 1.0), t_impact)

        # ---- 5. feedforward
        ddq = gait.curve("ddq", stance_right, tau)[0]
        # the filtered command's rate; on an axis whose filter is off (command_rate 0) vd_lim = vd_prev, so a
        # command step is not differentiated into a one-period spike
        a_cmd = params.command_ff * (vd_lim - vd_prev) / self.control_dt
        a_xy = ddq[:2] + a_cmd - (params.acc_kp * (p_a - p_star) + params.acc_kv * (v_tilde - vd) + params.acc_ki * v_int)
        qdd = ddq.at[:2].set(Rz @ a_xy)
        B = nm.B(dtype)
        u_ff, lam = idyn.feedforward_rhs(nm.inverse_dynamics(qpos, qvel, qdd, frames), B, kin.Jc)
        # torque-scale estimate theta (ff_adapt_gain 0: off, u_ff is the nominal model's, bit for bit)
        adapt = params.ff_adapt_gain > 0.0
        theta = jnp.where(adapt, state.ff_scale, jnp.ones_like(state.ff_scale))
        u_ff = jnp.where(adapt, theta * u_ff, u_ff)

        # ---- 6. PD on the stance manifold (+ leaky, clamped output integral; out_ki 0: off)
        e = params.kp * y + params.kd * dy
        use_int = jnp.any(params.out_ki > 0.0)
        out_int = jnp.where(impact, jnp.asarray(mirror.OUTPUT_SIGN, dtype) * state.out_int, state.out_int)
        e_int = jnp.clip(params.out_ki * out_int, -params.out_int_limit, params.out_int_limit)
        e = jnp.where(use_int, e + e_int, e)
        gear = jnp.asarray(nm.gear, dtype)
        tau_pd = self.pd_torque(kin, stance_right, params.stance_foot_pd, e, params.pd_coupling)
        # theta also scales the PD torque with weight ff_adapt_pd (0: off, the PD torque bit for bit)
        pd_scale = 1.0 + params.ff_adapt_pd * (theta - 1.0)
        u = u_ff + jnp.where(adapt & (params.ff_adapt_pd > 0.0), pd_scale * tau_pd, tau_pd) / gear

        # ---- 7. saturation (motor limits; stance foot also by the foot-moment limit, eq. 4)
        foot = jnp.where(stance_right, self.foot_right, self.foot_left)
        lim = params.torque_limit
        cap = params.foot_moment_cap * spec.FOOT_LENGTH / 2 * jnp.maximum(lam[2], 0.0) / gear[foot]
        cap = jnp.where(adapt, theta * cap, cap)  # lam is the nominal model's: theta rescales it to the plant
        lim_foot = jnp.where(params.foot_moment_cap > 0.0, jnp.minimum(lim[foot], cap), lim[foot])
        # heel side (toe-up torque, motor +; foot_moment_cap_heel 0: off, the bounds are -lim, lim bit for bit)
        # while a backward error runs the phase fast (step rate r > 1), the heel-side cap moves toward
        # foot_moment_cap_heel_fast (0: off, foot_moment_cap_heel bit for bit)
        c_fast = (params.foot_moment_cap_heel_fast > 0.0) & rate_on
        frac = jnp.clip((phase_rate - 1.0) / jnp.maximum(params.step_rate_max - 1.0, 1e-6), 0.0, 1.0)
        c_heel = jnp.where(c_fast, params.foot_moment_cap_heel
                           + frac * (params.foot_moment_cap_heel_fast - params.foot_moment_cap_heel),
                           params.foot_moment_cap_heel)
        cap_heel = c_heel * spec.FOOT_LENGTH / 2 * jnp.maximum(lam[2], 0.0) / gear[foot]
        cap_heel = jnp.where(adapt, theta * cap_heel, cap_heel)
        hi_foot = jnp.where(params.foot_moment_cap_heel > 0.0, jnp.minimum(lim[foot], cap_heel), lim_foot)
        lim = lim.at[foot].set(lim_foot)
        ctrl = jnp.clip(u, -lim, lim.at[foot].set(hi_foot))

        # ---- 8. updates of theta and the output integral, both frozen while their motors saturate
        clipped = jnp.abs(u - ctrl) > 0.0
        sag = jnp.where(stance_right, jnp.asarray(self.sagittal_right), jnp.asarray(self.sagittal_left))
        ff_j, pd_j = u_ff[sag] * gear[sag], tau_pd[sag]
        r = jnp.clip(jnp.sum(ff_j * pd_j) / (jnp.sum(ff_j * ff_j) + 1.0), -1.0, 1.0)
        r = r - params.ff_adapt_ref
        th_new = theta + self.control_dt * (params.ff_adapt_gain * r - params.ff_adapt_leak * (theta - 1.0))
        th_new = jnp.clip(th_new, params.ff_adapt_min, params.ff_adapt_max)
        window = (tau >= ADAPT_TAU[0]) & (tau <= ADAPT_TAU[1])
        ff_scale = jnp.where(adapt & window & ~jnp.any(clipped[sag]), th_new, theta)
        int_new = out_int * (1.0 - self.control_dt * params.out_int_leak) + self.control_dt * y
        bound = params.out_int_limit / jnp.maximum(params.out_ki, 1e-9)
        int_new = jnp.clip(int_new, -bound, bound)
        pd_sat = jnp.any(clipped & (jnp.arange(clipped.shape[0]) != foot))
        out_int = jnp.where(use_int & ~pd_sat, int_new, out_int)

        new = CtrlState(stance_right=stance_right, t_impact=t_impact, v_last=v_last,
                        v_sum=v_sum + v_a, n_samples=n_samples + 1.0, v_int=v_int,
                        n_steps=state.n_steps + impact.astype(jnp.int32), command=vd, ff_scale=ff_scale,
                        out_int=out_int)
        info = Info(tau=tau, stance_right=stance_right, impact=impact, y=y, dy=dy, ya=kin.y, yd=yd,
                    u_ff=u_ff, u=u, lam=lam, v_a=v_a, v_tilde=v_tilde, v_last=v_last, delta=delta, clamped=clamped,
                    ff_scale=theta)
        return ctrl, new, info

    def pd_torque(self, kin, stance_right, stance_foot_pd, e, pd_coupling):
        """Eq. 21's joint-side PD torque (10,) for the output PD terms e = K_p y + K_d dy (9,):
        -W^1/2 pinv(dy/dq_m W^1/2) e, W = 1 except stance_foot_pd (clipped to [0, 1]) at the stance foot;
        dy/dq_m the stance-manifold Jacobian with the entries outside decoupled_mask scaled by pd_coupling."""
        Jm = self.manifold_output_jacobian(kin)
        mask = jnp.asarray(self.decoupled_mask, e.dtype)
        mask = jnp.where(stance_right, mask[1], mask[0])
        c = jnp.clip(jnp.asarray(pd_coupling, e.dtype), 0.0, 1.0)
        Jm = Jm * (mask + c * (1.0 - mask))
        foot = jnp.where(stance_right, self.foot_right, self.foot_left)
        sqrt_w = jnp.ones(Jm.shape[1], e.dtype).at[foot].set(jnp.sqrt(jnp.clip(stance_foot_pd, 0.0, 1.0)))
        return -sqrt_w * idyn.min_norm_solve(Jm * sqrt_w[None, :], e)

    def manifold_output_jacobian(self, kin):
        """dy/dq_m (9, 10): outputs w.r.t. the motor joints with the stance sole flat (6 dof),
        the rods closed and the springs held (the other 12 dofs eliminated).

        The 12 constraints C = [stance sole x, y, z, pitch, yaw, roll; rods L, R; springs] are solved for
        the other dofs dq_o = X dq_m by block back-substitution in their structure, which is exact
        (tests/test_control.py compares it with the general solve -C_o^-1 C_m):
          * springs held: their rows select the spring dofs, so X_spring = 0;
          * a rod's length depends on its own leg's knee, tarsus and springs only (a distance is
            unchanged by the base and the hip joints): X_tarsus = -C_rod,m / C_rod,tarsus, per leg;
          * the sole's base columns are [I, -[x - p0]x R0] (position) and [0, E R0] (orientation), so the
            base twist is V^-1 of the orientation rows (3 x 3, by cross products) and then the position rows.
        No LAPACK call: on a CPU the general 12 x 12 solve cost ~10 us of the one-robot step."""
        C = jnp.concatenate([kin.Jc[:5], kin.J_roll, kin.Jc[5:]], axis=0)  # (12, nv)
        act, tar = jnp.asarray(self.act), self.tarsus
        Cm = C[:, act]  # (12, 10)
        X_t = -Cm[6:8] / jnp.stack([C[6, tar[0]], C[7, tar[1]]])[:, None]  # (2, 10) tarsus rates
        rhs = Cm[0:6] + C[0:6, tar[0], None] * X_t[0] + C[0:6, tar[1], None] * X_t[1]  # sole rows, motors + tarsi
        V = C[3:6, 3:6]  # orientation rows x base angular velocity
        adj = _cross(V[np.array([1, 2, 0])], V[np.array([2, 0, 1])]).T  # V^-1 det V
        X_w = -jnp.sum(adj[:, :, None] * rhs[None, 3:6], axis=1) / jnp.dot(V[0], adj[:, 0])  # (3, 10)
        X_v = -(rhs[0:3] + jnp.sum(C[0:3, 3:6, None] * X_w[None], axis=1))  # (3, 10)
        X_b = jnp.concatenate([X_v, X_w], axis=0)  # (6, 10) base twist
        Jy = kin.Jy
        return (Jy[:, act] + jnp.sum(Jy[:, 0:6, None] * X_b[None], axis=1)
                + Jy[:, tar[0], None] * X_t[0] + Jy[:, tar[1], None] * X_t[1])


def foot_placement(yd, delta):
    """Apply the foot-placement offset delta (2,) [m] to y^d (9,) (outputs 4, 5, 6; Sec. IV-B)."""
    roll, pitch, L, lp, lr = yd[0], yd[1], yd[4], yd[5], yd[6]
    px = -L * jnp.sin(lp + pitch)
    py = L * jnp.sin(lr + roll)
    pz = jnp.sqrt(jnp.maximum(L * L - px * px - py * py, 1e-6))
    qx, qy = px + delta[0], py + delta[1]
    L2 = jnp.sqrt(qx * qx + qy * qy + pz * pz)
    lp2 = jnp.arcsin(-qx / L2) - pitch
    lr2 = jnp.arcsin(qy / L2) - roll
    return yd.at[4].set(L2).at[5].set(lp2).at[6].set(lr2)


def lip_predict(x, v, t, omega):
    """Closed-form state (x(t), v(t)) of the linear inverted pendulum x'' = omega^2 x from (x, v) [m, m/s]."""
    c, s = jnp.cosh(omega * t), jnp.sinh(omega * t)
    return x * c + v * s / omega, x * omega * s + v * c


def reduced_model_offset(dx, dv, dv_cmd, t_left, step_time, z0, gain):
    """Foot-placement correction Delta_LIP (2,) [m] relative to the gait's own placement (Params.fp_model).

    Linear inverted pendulum of height z0 about the stance foot (omega^2 = g / z0), applied to the deviations
    from the gait: dx = p^a - p*(tau), dv = v^a - v*(tau) (pelvis relative to the stance sole, stance-sole yaw
    frame), dv_cmd = v^d - v_bar_{k-1} (the commanded change of the step velocity). The deviation at touch-down,
    t_left = T (1 - tau) from now, is predicted in closed form (lip_predict); moving the next foot by Delta
    relative to the pelvis changes the next step's initial LIP position by -Delta, so its end velocity deviates
    by dv_T cosh(omega T) - Delta omega sinh(omega T). Delta sets that to dv_T + gain (dv_cmd - dv_T): gain 1
    is deadbeat (the end of the next step at the command), gain 0 keeps the error. Zero without a deviation
    and with v^d = v_bar_{k-1}, so the nominal gait is unchanged."""
    omega = jnp.sqrt(G / jnp.maximum(z0, 0.1))
    _, dv_T = lip_predict(dx, dv, jnp.maximum(t_left, 0.0), omega)
    c, s = jnp.cosh(omega * step_time), jnp.sinh(omega * step_time)
    return (dv_T * (c - 1.0 + gain) - gain * dv_cmd) / (omega * s)


def step_rate_error(err, weight, backward):
    """The velocity error [m/s] the step rate reacts to (Params.step_rate_gain), from err = v~ - v^d (2,)
    (stance-sole yaw frame): |(w_x e_x', w_y e_y)|, with e_x' = e_x for a backward error (e_x < 0) and
    (1 - b) e_x for a forward one. w (1, 1), b 0: the 2-norm |v~ - v^d|."""
    ex = jnp.where(err[0] < 0.0, err[0], (1.0 - backward) * err[0])
    e = weight * jnp.stack([ex, err[1]])
    return jnp.sqrt(jnp.sum(e * e))


__all__ = ["WalkingController", "Params", "PRESETS", "PRESET_SOURCES", "ELEMENT_NAMES", "Obs", "CtrlState", "Info", "foot_placement",
           "reduced_model_offset", "lip_predict", "step_rate_error",
           "PAPER_KP", "PAPER_KD", "CONTROL_DT"]
