"""One closed-loop rollout as a pure function: controller at 1 kHz, MJX physics at 2 kHz.

    run = make_rollout(m, setup, controller)
    metrics, traj = run(mx, dx0, robot)            # one robot; the caller vmaps and jits

`lax.scan` over time (an outer scan over recorded frames, an inner one over the
control steps between frames), `jax.vmap` over robots by the caller with the
model's `in_axes` (hzd_jax.lab.plant.batched_model). Metrics are running sums in
the scan carry (static shapes). Once a rollout fails (fall, NaN / exploding
state, joint limit) its metrics freeze (jnp.where, so a NaN never enters a sum)
and its cause and time are kept; other robots are unaffected.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..model import spec
from .controller import Controller, Obs
from .plant import SceneIds

CONTROL_DT = 0.001  # [s]

#: Failure causes (column `cause` of the results table).
CAUSES = ("none", "fall", "nan", "joint_limit")
CAUSE_NONE, CAUSE_FALL, CAUSE_NAN, CAUSE_JOINT_LIMIT = range(4)

#: A foot counts as in contact when one of its spheres is within this of the ground [m].
CONTACT_DIST = 1e-3
#: A touchdown counts as a step after at least this long in the air [s].
MIN_AIR_TIME = 0.05


def _pytree(cls, data, meta=()):
    return jax.tree_util.register_dataclass(cls, data_fields=list(data), meta_fields=list(meta))


@dataclasses.dataclass(frozen=True)
class RobotInputs:
    """Per-robot traced inputs of a rollout (batched over robots by the caller).

    ctrl_params: the controller's params pytree (gains already scaled).
    commands: (n_seg, 2) joystick schedule (vx, vy) [m/s]; segment i holds for t in [i hold, (i+1) hold).
    push_force: (3,) world force on the pelvis while the push is active [N].
    push_time: () earliest push start [s]; push_phase: () controller phase at which it starts [-];
    push_duration: () [s].
    qpos_noise: () std of N(0, std^2) noise on each measured qpos entry [m or rad].
    qvel_noise: () std of N(0, std^2) noise on each measured qvel entry [m/s or rad/s].
    delay: () int32 measurement delay [control steps].
    mass: () total robot mass of this plant [kg] (for the cost of transport).
    key: (2,) uint32 PRNG key of the sensor noise.
    """

    ctrl_params: Any
    commands: jax.Array
    push_force: jax.Array
    push_time: jax.Array
    push_phase: jax.Array
    push_duration: jax.Array
    qpos_noise: jax.Array
    qvel_noise: jax.Array
    delay: jax.Array
    mass: jax.Array
    key: jax.Array


_pytree(RobotInputs, ("ctrl_params", "commands", "push_force", "push_time", "push_phase", "push_duration",
                      "qpos_noise", "qvel_noise", "delay", "mass", "key"))


@dataclasses.dataclass(frozen=True)
class Setup:
    """Static settings of a rollout.

    n_frames: recorded frames; record_every: control steps per frame (n_control = n_frames x record_every).
    command_hold: joystick segment length [s].
    min_height [m], max_tilt [rad], joint_limit_margin [rad], max_speed: failure thresholds.
    max_delay: size - 1 of the measurement buffer [control steps].
    ids: scene indices (SceneIds). jnt_lo, jnt_hi: (16,) leg joint ranges [rad] (-inf/inf if unlimited).
    record: whether to return trajectories (False: metrics only).
    """

    n_frames: int
    record_every: int
    command_hold: float
    min_height: float
    max_tilt: float
    joint_limit_margin: float
    max_speed: float
    max_delay: int
    ids: SceneIds
    jnt_lo: np.ndarray
    jnt_hi: np.ndarray
    record: bool = True

    @property
    def n_control(self) -> int:
        return self.n_frames * self.record_every


@dataclasses.dataclass(frozen=True)
class Metrics:
    """Running metrics of one rollout (the scan carry); finalized by hzd_jax.lab.metrics.finalize.

    alive: () bool; fail_time: () time of failure [s] (duration if none); cause: () int32 (CAUSES).
    n: () control steps survived. vel_sq: () sum of |v_xy - v_cmd|^2 [m^2/s^2].
    out_sq: () sum of the mean squared output error [rad^2 or m^2]. tau_sq: (10,) sum of joint torque^2 [N^2 m^2].
    tau_peak: (10,) max |joint torque| [N m]. energy: () sum |tau qdot| dt over the motors [J].
    steps: () touchdowns. slip: () horizontal sole travel while in contact [m].
    height_min: () min pelvis height above the lowest foot point [m]. tilt_max: () [rad].
    achilles_max: () max |achilles length - 0.5012| [m]. p0, p1: (2,) start and last pelvis xy [m].
    """

    alive: jax.Array
    fail_time: jax.Array
    cause: jax.Array
    n: jax.Array
    vel_sq: jax.Array
    out_sq: jax.Array
    tau_sq: jax.Array
    tau_peak: jax.Array
    energy: jax.Array
    steps: jax.Array
    slip: jax.Array
    height_min: jax.Array
    tilt_max: jax.Array
    achilles_max: jax.Array
    p0: jax.Array
    p1: jax.Array


_pytree(Metrics, tuple(f.name for f in dataclasses.fields(Metrics)))


@dataclasses.dataclass(frozen=True)
class Frame:
    """One recorded frame (stacked over time: leading axis n_frames).

    qpos (23,), qvel (22,) true state; tau (10,) joint torque [N m]; command (2,) [m/s];
    tracking_error (n_outputs,); push: () push active; contact: (2,) feet in contact.
    """

    qpos: jax.Array
    qvel: jax.Array
    tau: jax.Array
    command: jax.Array
    tracking_error: jax.Array
    push: jax.Array
    contact: jax.Array


_pytree(Frame, tuple(f.name for f in dataclasses.fields(Frame)))


def make_setup(m, ids: SceneIds, duration: float, record_hz: float, failure, max_delay: int,
               command_hold: float, record: bool = True) -> Setup:
    every = int(round(1.0 / (record_hz * CONTROL_DT)))
    n_frames = int(round(duration / CONTROL_DT)) // every
    lim = m.jnt_limited[ids.leg_jnt].astype(bool)
    lo = np.where(lim, m.jnt_range[ids.leg_jnt, 0], -np.inf).astype(np.float32)
    hi = np.where(lim, m.jnt_range[ids.leg_jnt, 1], np.inf).astype(np.float32)
    return Setup(n_frames=n_frames, record_every=every, command_hold=float(command_hold),
                 min_height=float(failure.min_height), max_tilt=float(np.deg2rad(failure.max_tilt_deg)),
                 joint_limit_margin=float(failure.joint_limit_margin), max_speed=float(failure.max_speed),
                 max_delay=int(max_delay), ids=ids, jnt_lo=lo, jnt_hi=hi, record=record)


def make_rollout(m, setup: Setup, controller: Controller):
    """A pure function (mx, dx0, robot: RobotInputs) -> (Metrics, Frame stacked or None). Not jitted.

    dx0: mjx.Data whose qpos, qvel are the robot's start state (the physics recomputes everything
    else at its first step; the rollout refreshes the kinematics for its initial metrics)."""
    from mujoco import mjx

    n_sub = int(round(CONTROL_DT / m.opt.timestep))
    nq, nv = m.nq, m.nv
    ids = setup.ids
    qa_v = np.asarray(spec.ACTUATED_QVEL)
    tid = np.array([m.tendon(f"{s}_achilles").id for s in spec.SIDES])
    feet = jnp.asarray(ids.foot_geoms)  # (2, 2)
    pelvis = ids.pelvis
    f32 = jnp.float32

    def foot_contact(dx):
        c = dx._impl.contact
        g = c.geom  # (ncon, 2)
        near = c.dist < CONTACT_DIST
        hit = jnp.stack([((g[:, 0:1] == feet[s]) | (g[:, 1:2] == feet[s])).any(axis=1) for s in range(2)])
        return (hit & near[None]).any(axis=1)  # (2,)

    def run(mx, dx0, robot: RobotInputs):
        # dx0's qpos/qvel are the start state (a keyframe or a gait's x0, raised onto the terrain);
        # its positions (sites: the initial soles) are recomputed for that state and this robot's model
        dx0 = mjx.kinematics(mx, dx0)
        obs0 = Obs(qpos=dx0.qpos, qvel=dx0.qvel, time=jnp.zeros((), f32), command=robot.commands[0])
        cstate0 = controller.init(robot.ctrl_params, obs0)
        s0 = jnp.concatenate([dx0.qpos, dx0.qvel])
        z10 = jnp.zeros(10, f32)
        m0 = Metrics(alive=jnp.array(True), fail_time=jnp.asarray(setup.n_control * CONTROL_DT, f32),
                     cause=jnp.asarray(CAUSE_NONE, jnp.int32), n=jnp.zeros((), jnp.int32),
                     vel_sq=jnp.zeros((), f32), out_sq=jnp.zeros((), f32), tau_sq=z10, tau_peak=z10,
                     energy=jnp.zeros((), f32), steps=jnp.zeros((), jnp.int32), slip=jnp.zeros((), f32),
                     height_min=jnp.asarray(np.inf, f32), tilt_max=jnp.zeros((), f32),
                     achilles_max=jnp.zeros((), f32), p0=dx0.qpos[:2], p1=dx0.qpos[:2])
        carry0 = dict(dx=dx0, cstate=cstate0, buf=jnp.tile(s0[None], (setup.max_delay + 1, 1)),
                      push_t0=jnp.asarray(np.inf, f32), k=jnp.zeros((), jnp.int32), met=m0,
                      contact=jnp.ones(2, bool), air=jnp.zeros(2, f32),
                      sole=dx0.site_xpos[ids.sole_sites])
        n_seg = robot.commands.shape[0]

        def control_step(c, _):
            dx, k, met = c["dx"], c["k"], c["met"]
            t = k.astype(f32) * CONTROL_DT
            # --- sensing: delay buffer, then white noise (N(0, std^2) per entry, key folded with the step)
            buf = jnp.concatenate([jnp.concatenate([dx.qpos, dx.qvel])[None], c["buf"][:-1]])
            meas = buf[jnp.clip(robot.delay, 0, setup.max_delay)]
            kp_, kv_ = jax.random.split(jax.random.fold_in(robot.key, k))
            qpos_m = meas[:nq] + robot.qpos_noise * jax.random.normal(kp_, (nq,), f32)
            quat = qpos_m[3:7]
            qpos_m = qpos_m.at[3:7].set(quat / jnp.linalg.norm(quat))
            qvel_m = meas[nq:] + robot.qvel_noise * jax.random.normal(kv_, (nv,), f32)
            seg = jnp.clip(jnp.floor(t / setup.command_hold).astype(jnp.int32), 0, n_seg - 1)
            cmd = robot.commands[seg]
            ctrl, cstate, info = controller.step(robot.ctrl_params, c["cstate"],
                                                 Obs(qpos=qpos_m, qvel=qvel_m, time=t, command=cmd))
            # --- push on the pelvis, started at the first step with t >= push_time and phase >= push_phase
            trig = jnp.isinf(c["push_t0"]) & (t >= robot.push_time) & (info.phase >= robot.push_phase)
            push_t0 = jnp.where(trig, t, c["push_t0"])
            active = (t >= push_t0) & (t < push_t0 + robot.push_duration)
            xfrc = jnp.zeros_like(dx.xfrc_applied).at[pelvis, :3].set(jnp.where(active, robot.push_force, 0.0))
            dx = dx.replace(ctrl=ctrl.astype(dx.ctrl.dtype), xfrc_applied=xfrc)
            dx = jax.lax.fori_loop(0, n_sub, lambda _, d: mjx.step(mx, d), dx)
            # --- failure checks
            t1 = t + CONTROL_DT
            finite = jnp.isfinite(dx.qpos).all() & jnp.isfinite(dx.qvel).all()
            finite = finite & (jnp.abs(dx.qvel).max() < setup.max_speed)
            low_pt = dx.site_xpos[ids.toe_heel_sites, 2].min()  # toe/heel sites: lowest points of the contact spheres
            height = dx.qpos[2] - low_pt
            cos_tilt = jnp.clip(dx.xmat[pelvis, 2, 2], -1.0, 1.0)
            tilt = jnp.arccos(cos_tilt)
            fall = (height < setup.min_height) | (tilt > setup.max_tilt)
            q = dx.qpos[ids.leg_qpos]
            jl = ((q < setup.jnt_lo - setup.joint_limit_margin) | (q > setup.jnt_hi + setup.joint_limit_margin)).any()
            cause = jnp.where(~finite, CAUSE_NAN, jnp.where(fall, CAUSE_FALL, jnp.where(jl, CAUSE_JOINT_LIMIT, CAUSE_NONE)))
            newly = met.alive & (cause != CAUSE_NONE)
            alive = met.alive & ~newly
            # --- metric increments (only while alive; jnp.where keeps NaN out of the sums)
            tau = dx.qfrc_actuator[qa_v]
            contact = foot_contact(dx)
            sole = dx.site_xpos[ids.sole_sites]
            air = jnp.where(contact, 0.0, c["air"] + CONTROL_DT)
            touchdown = contact & ~c["contact"] & (c["air"] >= MIN_AIR_TIME)
            slip = jnp.where(contact & c["contact"], jnp.linalg.norm(sole[:, :2] - c["sole"][:, :2], axis=1), 0.0).sum()
            upd = lambda old, new: jnp.where(alive, new, old)  # noqa: E731
            met = Metrics(
                alive=alive, fail_time=jnp.where(newly, t1, met.fail_time), cause=jnp.where(newly, cause, met.cause),
                n=upd(met.n, met.n + 1),
                vel_sq=upd(met.vel_sq, met.vel_sq + jnp.sum((dx.qvel[:2] - cmd) ** 2)),
                out_sq=upd(met.out_sq, met.out_sq + jnp.mean(info.tracking_error ** 2)),
                tau_sq=upd(met.tau_sq, met.tau_sq + tau ** 2),
                tau_peak=upd(met.tau_peak, jnp.maximum(met.tau_peak, jnp.abs(tau))),
                energy=upd(met.energy, met.energy + jnp.sum(jnp.abs(tau * dx.qvel[qa_v])) * CONTROL_DT),
                steps=upd(met.steps, met.steps + touchdown.sum().astype(jnp.int32)),
                slip=upd(met.slip, met.slip + slip),
                height_min=upd(met.height_min, jnp.minimum(met.height_min, height)),
                tilt_max=upd(met.tilt_max, jnp.maximum(met.tilt_max, tilt)),
                achilles_max=upd(met.achilles_max, jnp.maximum(
                    met.achilles_max, jnp.abs(dx.ten_length[tid] - spec.ACHILLES_LENGTH).max())),
                p0=met.p0, p1=upd(met.p1, dx.qpos[:2]),
            )
            nc = dict(dx=dx, cstate=cstate, buf=buf, push_t0=push_t0, k=k + 1, met=met,
                      contact=contact, air=air, sole=sole)
            frame = Frame(qpos=dx.qpos, qvel=dx.qvel, tau=tau, command=cmd,
                          tracking_error=info.tracking_error.astype(f32), push=active, contact=contact)
            return nc, frame

        def frame_step(c, _):
            c, frames = jax.lax.scan(control_step, c, None, length=setup.record_every)
            last = jax.tree_util.tree_map(lambda x: x[-1], frames)
            return c, (last if setup.record else None)

        c, traj = jax.lax.scan(frame_step, carry0, None, length=setup.n_frames)
        return c["met"], traj

    return run
