"""The rollout engine: any controller (hzd_jax.interface.Controller) closed around the simulated robot.

    setup = make_setup(m, scene_ids(m), duration, record_hz, FailureRule())
    run = make_rollout(m, setup, controller)
    metrics, frames = run(mx, dx0, robot)                  # MJX; the caller vmaps (robots) and jits
    metrics, frames = rollout_mujoco(m, setup, controller, robot, qpos0, qvel0)   # MuJoCo C, one robot

Every control step (CONTROL_DT) does the same in both engines, in one shared piece of code
(`_Loop`): sensing (a delay buffer of the true state, then white noise), the controller, the push
on the pelvis, n_sub physics steps, the failure checks of FailureRule and the running metrics.
MJX runs it as `lax.scan` over recorded frames (an inner scan over the control steps between
frames); MuJoCo C steps the physics in C and the rest jitted, as the independent oracle.

Metrics are running sums in the scan carry (static shapes). Once a rollout fails (fall, NaN /
exploding state, joint limit) its metrics freeze (jnp.where, so a NaN never enters a sum) and
its cause and time are kept; other robots of a batch are unaffected. Pure functions (no jit here).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..interface import (CAUSE_FALL, CAUSE_JOINT_LIMIT, CAUSE_NAN, CAUSE_NONE, CONTROL_DT, Controller, FailureRule,
                         Obs)
from ..model import spec

#: A foot counts as in contact when one of its spheres is within this of the ground [m].
CONTACT_DIST = 1e-3
#: A touchdown counts as a step after at least this long in the air [s].
MIN_AIR_TIME = 0.05


def _pytree(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    jax.tree_util.register_dataclass(cls, data_fields=[f.name for f in dataclasses.fields(cls)], meta_fields=[])
    return cls


# ------------------------------------------------------------------ scene indices
@dataclasses.dataclass(frozen=True)
class SceneIds:
    """Indices resolved once per scene (static).

    robot_bodies: (nb,) body ids of the robot. spring_joints: (4,) joint ids of the springs.
    colliding: (ng,) geom ids that collide. floor: floor geom id. step: step-box geom id or -1.
    pelvis: body id. foot_geoms: (2, 2) geom ids of (toe, heel) per side (left, right).
    sole_sites: (2,) site ids of the soles; toe_heel_sites: (4,) left toe, heel, right toe, heel.
    leg_qpos: (16,) qpos indices of the leg joints; leg_jnt: (16,) their joint ids.
    """

    robot_bodies: np.ndarray
    spring_joints: np.ndarray
    colliding: np.ndarray
    floor: int
    step: int
    pelvis: int
    foot_geoms: np.ndarray
    sole_sites: np.ndarray
    toe_heel_sites: np.ndarray
    leg_qpos: np.ndarray
    leg_jnt: np.ndarray


def scene_ids(m) -> SceneIds:
    """The SceneIds of a scene model (mujoco.MjModel)."""
    import mujoco

    bodies = np.array([b for b in range(1, m.nbody)])
    springs = np.array([m.joint(f"{s}_{j}").id for s in spec.SIDES for j in spec.SPRING_JOINTS])
    colliding = np.nonzero((m.geom_contype | m.geom_conaffinity) > 0)[0]
    step = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "step")
    feet = np.array([[m.geom(f"{s}_{k}").id for k in ("toe", "heel")] for s in spec.SIDES])
    soles = np.array([m.site(f"{s}_sole").id for s in spec.SIDES])
    th = np.array([m.site(f"{s}_{k}").id for s in spec.SIDES for k in ("toe", "heel")])
    leg_jnt = np.array([m.joint(n).id for n in spec.JOINT_NAMES])
    return SceneIds(bodies, springs, colliding, int(m.geom("floor").id), int(step), int(m.body("pelvis").id),
                    feet, soles, th, np.asarray(m.jnt_qposadr[leg_jnt]), leg_jnt)


# ------------------------------------------------------------------ inputs, settings, outputs
@_pytree
class RobotInputs:
    """Per-robot traced inputs of a rollout (batched over robots by the caller).

    ctrl_params: the controller's params pytree.
    commands: (n_seg, 2) joystick schedule (vx, vy) [m/s]; command_times: (n_seg,) start of each
        segment [s], increasing, command_times[0] = 0 (segment i holds from command_times[i] on).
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
    command_times: jax.Array
    push_force: jax.Array
    push_time: jax.Array
    push_phase: jax.Array
    push_duration: jax.Array
    qpos_noise: jax.Array
    qvel_noise: jax.Array
    delay: jax.Array
    mass: jax.Array
    key: jax.Array


def robot_inputs(ctrl_params, commands, mass: float, command_times=None, push_force=(0.0, 0.0, 0.0),
                 push_time: float = np.inf, push_phase: float = 0.0, push_duration: float = 0.0,
                 qpos_noise: float = 0.0, qvel_noise: float = 0.0, delay: int = 0, seed: int = 0) -> RobotInputs:
    """RobotInputs of one robot (float32), by default unpushed, without noise or delay. The leaves are host
    (NumPy) arrays, so that many robots stack on the host (`stack_inputs`) and reach the device in one
    transfer per leaf; ctrl_params is kept as given.

    commands: (n_seg, 2) or (2,) [m/s]; command_times: (n_seg,) [s] (default: 0 for a single segment)."""
    f32 = np.float32
    commands = np.asarray(commands, np.float32).reshape(-1, 2)
    if command_times is None:
        if len(commands) != 1:
            raise ValueError(f"{len(commands)} command segments need their command_times")
        command_times = np.zeros(1)
    return RobotInputs(
        ctrl_params=ctrl_params, commands=commands, command_times=np.asarray(command_times, f32),
        push_force=np.asarray(push_force, f32), push_time=np.asarray(push_time, f32),
        push_phase=np.asarray(push_phase, f32), push_duration=np.asarray(push_duration, f32),
        qpos_noise=np.asarray(qpos_noise, f32), qvel_noise=np.asarray(qvel_noise, f32),
        delay=np.asarray(delay, np.int32), mass=np.asarray(mass, f32), key=np.asarray(jax.random.PRNGKey(seed)))


def stack_inputs(robots: list) -> RobotInputs:
    """One batched RobotInputs (leading axis: the robots) of a list of them, stacked on the host (NumPy):
    a leaf per robot never becomes a device array of its own."""
    return jax.tree_util.tree_map(lambda *x: np.stack([np.asarray(a) for a in x]), *robots)


@dataclasses.dataclass(frozen=True)
class Setup:
    """Static settings of a rollout.

    n_frames: recorded frames; record_every: control steps per frame (n_control = n_frames x record_every).
    failure: the failure rule. max_delay: size - 1 of the measurement buffer [control steps].
    ids: scene indices (SceneIds). jnt_lo, jnt_hi: (16,) leg joint ranges [rad] (-inf/inf if unlimited).
    record: whether to return frames (False: metrics only).
    record_extra: whether frames carry the controller's own diagnostics (ControlInfo.extra).
    """

    n_frames: int
    record_every: int
    failure: FailureRule
    max_delay: int
    ids: SceneIds
    jnt_lo: np.ndarray
    jnt_hi: np.ndarray
    record: bool = True
    record_extra: bool = False

    @property
    def n_control(self) -> int:
        return self.n_frames * self.record_every


@_pytree
class Metrics:
    """Running metrics of one rollout (the scan carry); finalized by hzd_jax.sim.metrics.finalize.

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


@_pytree
class Frame:
    """One recorded control step (stacked over time: leading axis n_frames).

    qpos (23,), qvel (22,) true state after the step; tau (10,) joint torque [N m]; ctrl (10,) motor
    command [N m]; command (2,) [m/s]; tracking_error (n_outputs,); phase () [-]; impact () bool, the
    controller ended a step in one of the frame's control steps (the others: the frame's last step, so that
    a frame recorded below 1 kHz keeps every step's end); push () push active; contact (2,) feet in contact; alive () bool, no
    failure so far; extra: the controller's diagnostics (() unless Setup.record_extra).
    """

    qpos: jax.Array
    qvel: jax.Array
    tau: jax.Array
    ctrl: jax.Array
    command: jax.Array
    tracking_error: jax.Array
    phase: jax.Array
    impact: jax.Array
    push: jax.Array
    contact: jax.Array
    alive: jax.Array
    extra: Any


@_pytree
class Phys:
    """What the loop reads from the physics after a control step (either engine).

    qpos (23,), qvel (22,); toe_heel_z (4,) heights of the toe/heel sites [m]; pelvis_zz () z-z entry of
    the pelvis orientation; tau (10,) actuated joint torques [N m]; achilles (2,) rod lengths [m];
    contact (2,) feet in contact; sole (2, 3) sole positions [m].
    """

    qpos: jax.Array
    qvel: jax.Array
    toe_heel_z: jax.Array
    pelvis_zz: jax.Array
    tau: jax.Array
    achilles: jax.Array
    contact: jax.Array
    sole: jax.Array


def make_setup(m, ids: SceneIds, duration: float, record_hz: float, failure: FailureRule | None = None,
               max_delay: int = 0, record: bool = True, record_extra: bool = False) -> Setup:
    """Setup for `duration` seconds recorded at record_hz (a divisor of 1 / CONTROL_DT)."""
    every = int(round(1.0 / (record_hz * CONTROL_DT)))
    n_frames = int(round(duration / CONTROL_DT)) // every
    lim = m.jnt_limited[ids.leg_jnt].astype(bool)
    lo = np.where(lim, m.jnt_range[ids.leg_jnt, 0], -np.inf).astype(np.float32)
    hi = np.where(lim, m.jnt_range[ids.leg_jnt, 1], np.inf).astype(np.float32)
    return Setup(n_frames=n_frames, record_every=every, failure=failure or FailureRule(), max_delay=int(max_delay),
                 ids=ids, jnt_lo=lo, jnt_hi=hi, record=record, record_extra=record_extra)


# ------------------------------------------------------------------ the control step, shared by both engines
class _Loop:
    """The parts of one control step around the physics: `pre` (sensing, controller, push) and `post`
    (failure checks, metrics, the frame). Carry: dict(cstate, buf, push_t0, k, met, contact, air, sole)."""

    def __init__(self, m, setup: Setup, controller: Controller):
        self.setup, self.controller = setup, controller
        self.nq, self.nv = m.nq, m.nv
        self.n_sub = int(round(CONTROL_DT / m.opt.timestep))
        self.qa_v = np.asarray(spec.ACTUATED_QVEL)
        self.tid = np.array([m.tendon(f"{s}_achilles").id for s in spec.SIDES])

    def init(self, robot: RobotInputs, phys: Phys):
        setup, f32 = self.setup, jnp.float32
        obs0 = Obs(qpos=phys.qpos, qvel=phys.qvel, time=jnp.zeros((), f32), command=robot.commands[0])
        cstate0 = self.controller.init(robot.ctrl_params, obs0)
        s0 = jnp.concatenate([phys.qpos, phys.qvel])
        z10 = jnp.zeros(10, f32)
        m0 = Metrics(alive=jnp.array(True), fail_time=jnp.asarray(setup.n_control * CONTROL_DT, f32),
                     cause=jnp.asarray(CAUSE_NONE, jnp.int32), n=jnp.zeros((), jnp.int32),
                     vel_sq=jnp.zeros((), f32), out_sq=jnp.zeros((), f32), tau_sq=z10, tau_peak=z10,
                     energy=jnp.zeros((), f32), steps=jnp.zeros((), jnp.int32), slip=jnp.zeros((), f32),
                     height_min=jnp.asarray(np.inf, f32), tilt_max=jnp.zeros((), f32),
                     achilles_max=jnp.zeros((), f32), p0=phys.qpos[:2], p1=phys.qpos[:2])
        return dict(cstate=cstate0, buf=jnp.tile(s0[None], (setup.max_delay + 1, 1)),
                    push_t0=jnp.asarray(np.inf, f32), k=jnp.zeros((), jnp.int32), met=m0,
                    contact=jnp.ones(2, bool), air=jnp.zeros(2, f32), sole=phys.sole)

    def pre(self, c, robot: RobotInputs, qpos, qvel):
        """(ctrl, pelvis force (3,), step dict) of control step c['k'] from the true state (qpos, qvel)."""
        setup, nq, nv, f32 = self.setup, self.nq, self.nv, jnp.float32
        k = c["k"]
        t = k.astype(f32) * CONTROL_DT
        # --- sensing: delay buffer, then white noise (N(0, std^2) per entry, key folded with the step)
        buf = jnp.concatenate([jnp.concatenate([qpos, qvel])[None], c["buf"][:-1]])
        meas = buf[jnp.clip(robot.delay, 0, setup.max_delay)]
        kp_, kv_ = jax.random.split(jax.random.fold_in(robot.key, k))
        qpos_m = meas[:nq] + robot.qpos_noise * jax.random.normal(kp_, (nq,), f32)
        quat = qpos_m[3:7]
        qpos_m = qpos_m.at[3:7].set(quat / jnp.linalg.norm(quat))
        qvel_m = meas[nq:] + robot.qvel_noise * jax.random.normal(kv_, (nv,), f32)
        n_seg = robot.commands.shape[0]
        seg = jnp.clip(jnp.sum(robot.command_times <= t) - 1, 0, n_seg - 1)
        cmd = robot.commands[seg]
        ctrl, cstate, info = self.controller.step(robot.ctrl_params, c["cstate"],
                                                  Obs(qpos=qpos_m, qvel=qvel_m, time=t, command=cmd))
        # --- push on the pelvis, started at the first step with t >= push_time and phase >= push_phase
        trig = jnp.isinf(c["push_t0"]) & (t >= robot.push_time) & (info.phase >= robot.push_phase)
        push_t0 = jnp.where(trig, t, c["push_t0"])
        active = (t >= push_t0) & (t < push_t0 + robot.push_duration)
        force = jnp.where(active, robot.push_force, 0.0)
        step = dict(t=t, cmd=cmd, ctrl=ctrl, info=info, active=active, cstate=cstate, buf=buf, push_t0=push_t0)
        return ctrl, force, step

    def post(self, c, step, ph: Phys):
        """(carry, Frame) after the physics of a control step."""
        setup, f32 = self.setup, jnp.float32
        met, t, cmd, info = c["met"], step["t"], step["cmd"], step["info"]
        fail = setup.failure
        t1 = t + CONTROL_DT
        finite = jnp.isfinite(ph.qpos).all() & jnp.isfinite(ph.qvel).all()
        finite = finite & (jnp.abs(ph.qvel).max() < fail.max_speed)
        low_pt = ph.toe_heel_z.min()  # toe/heel sites: lowest points of the contact spheres
        height = ph.qpos[2] - low_pt
        tilt = jnp.arccos(jnp.clip(ph.pelvis_zz, -1.0, 1.0))
        fall = (height < fail.min_height) | (tilt > fail.max_tilt)
        q = ph.qpos[setup.ids.leg_qpos]
        jl = ((q < setup.jnt_lo - fail.joint_limit_margin) | (q > setup.jnt_hi + fail.joint_limit_margin)).any()
        cause = jnp.where(~finite, CAUSE_NAN, jnp.where(fall, CAUSE_FALL, jnp.where(jl, CAUSE_JOINT_LIMIT, CAUSE_NONE)))
        newly = met.alive & (cause != CAUSE_NONE)
        alive = met.alive & ~newly
        # --- metric increments (only while alive; jnp.where keeps NaN out of the sums)
        tau, contact, sole = ph.tau, ph.contact, ph.sole
        air = jnp.where(contact, 0.0, c["air"] + CONTROL_DT)
        touchdown = contact & ~c["contact"] & (c["air"] >= MIN_AIR_TIME)
        slip = jnp.where(contact & c["contact"], jnp.linalg.norm(sole[:, :2] - c["sole"][:, :2], axis=1), 0.0).sum()
        upd = lambda old, new: jnp.where(alive, new, old)  # noqa: E731
        met = Metrics(
            alive=alive, fail_time=jnp.where(newly, t1, met.fail_time), cause=jnp.where(newly, cause, met.cause),
            n=upd(met.n, met.n + 1),
            vel_sq=upd(met.vel_sq, met.vel_sq + jnp.sum((ph.qvel[:2] - cmd) ** 2)),
            out_sq=upd(met.out_sq, met.out_sq + jnp.mean(info.tracking_error ** 2)),
            tau_sq=upd(met.tau_sq, met.tau_sq + tau ** 2),
            tau_peak=upd(met.tau_peak, jnp.maximum(met.tau_peak, jnp.abs(tau))),
            energy=upd(met.energy, met.energy + jnp.sum(jnp.abs(tau * ph.qvel[self.qa_v])) * CONTROL_DT),
            steps=upd(met.steps, met.steps + touchdown.sum().astype(jnp.int32)),
            slip=upd(met.slip, met.slip + slip),
            height_min=upd(met.height_min, jnp.minimum(met.height_min, height)),
            tilt_max=upd(met.tilt_max, jnp.maximum(met.tilt_max, tilt)),
            achilles_max=upd(met.achilles_max, jnp.maximum(
                met.achilles_max, jnp.abs(ph.achilles - spec.ACHILLES_LENGTH).max())),
            p0=met.p0, p1=upd(met.p1, ph.qpos[:2]),
        )
        nc = dict(cstate=step["cstate"], buf=step["buf"], push_t0=step["push_t0"], k=c["k"] + 1, met=met,
                  contact=contact, air=air, sole=sole)
        frame = Frame(qpos=ph.qpos, qvel=ph.qvel, tau=tau, ctrl=step["ctrl"], command=cmd,
                      tracking_error=info.tracking_error.astype(f32), phase=info.phase, impact=info.impact,
                      push=step["active"], contact=contact, alive=alive,
                      extra=info.extra if setup.record_extra else ())
        return nc, frame


def make_rollout(m, setup: Setup, controller: Controller):
    """The MJX engine: a pure function (mx, dx0, robot: RobotInputs) -> (Metrics, Frame stacked or None).
    Not jitted.

    dx0: mjx.Data whose qpos, qvel are the robot's start state (the physics recomputes everything
    else at its first step; the rollout refreshes the kinematics for its initial metrics)."""
    from mujoco import mjx

    loop = _Loop(m, setup, controller)
    ids = setup.ids
    feet = jnp.asarray(ids.foot_geoms)  # (2, 2)
    pelvis = ids.pelvis

    def foot_contact(dx):
        c = dx._impl.contact
        g = c.geom  # (ncon, 2)
        near = c.dist < CONTACT_DIST
        hit = jnp.stack([((g[:, 0:1] == feet[s]) | (g[:, 1:2] == feet[s])).any(axis=1) for s in range(2)])
        return (hit & near[None]).any(axis=1)  # (2,)

    def phys(dx) -> Phys:
        return Phys(qpos=dx.qpos, qvel=dx.qvel, toe_heel_z=dx.site_xpos[ids.toe_heel_sites, 2],
                    pelvis_zz=dx.xmat[pelvis, 2, 2], tau=dx.qfrc_actuator[loop.qa_v],
                    achilles=dx.ten_length[loop.tid], contact=foot_contact(dx), sole=dx.site_xpos[ids.sole_sites])

    def run(mx, dx0, robot: RobotInputs):
        # dx0's qpos/qvel are the start state (a keyframe or a gait's x0, raised onto the terrain);
        # its positions (sites: the initial soles) are recomputed for that state and this robot's model
        dx0 = mjx.kinematics(mx, dx0)
        carry0 = dict(dx=dx0, c=loop.init(robot, phys(dx0)))

        def control_step(cc, _):
            dx, c = cc["dx"], cc["c"]
            ctrl, force, step = loop.pre(c, robot, dx.qpos, dx.qvel)
            xfrc = jnp.zeros_like(dx.xfrc_applied).at[pelvis, :3].set(force)
            dx = dx.replace(ctrl=ctrl.astype(dx.ctrl.dtype), xfrc_applied=xfrc)
            dx = jax.lax.fori_loop(0, loop.n_sub, lambda _, d: mjx.step(mx, d), dx)
            c, frame = loop.post(c, step, phys(dx))
            return dict(dx=dx, c=c), frame

        def frame_step(cc, _):
            cc, frames = jax.lax.scan(control_step, cc, None, length=setup.record_every)
            last = jax.tree_util.tree_map(lambda x: x[-1], frames)
            last = dataclasses.replace(last, impact=jnp.any(frames.impact, axis=0))
            return cc, (last if setup.record else None)

        cc, traj = jax.lax.scan(frame_step, carry0, None, length=setup.n_frames)
        return cc["c"]["met"], traj

    return run


_LOOP_CACHE: list = []  # [(m, setup, controller, (init, pre, post))], the last few (jit compiles once per triple)


def _jitted_loop(loop: _Loop, m, setup: Setup, controller: Controller):
    for mm, ss, cc, fns in _LOOP_CACHE:
        if mm is m and ss is setup and cc is controller:
            return fns
    fns = (jax.jit(loop.init), jax.jit(loop.pre), jax.jit(loop.post))
    _LOOP_CACHE.append((m, setup, controller, fns))
    del _LOOP_CACHE[:-4]
    return fns


def rollout_mujoco(m, setup: Setup, controller: Controller, robot: RobotInputs, qpos0, qvel0,
                   stop_at_failure: bool = True):
    """The MuJoCo C engine: one robot of plant model m (mujoco.MjModel, float64 physics) with the control
    loop jitted (float32). Returns (Metrics, Frame) as NumPy, one frame per recorded control step run
    (the run stops at the first failure unless stop_at_failure is False)."""
    import mujoco

    loop = _Loop(m, setup, controller)
    ids = setup.ids
    feet = [set(ids.foot_geoms[s].tolist()) for s in range(2)]
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos0, qvel0
    mujoco.mj_forward(m, d)
    f32 = np.float32

    def phys() -> Phys:
        con = np.zeros(2, bool)
        for i in range(d.ncon):
            ct = d.contact[i]
            if ct.dist < CONTACT_DIST:
                for s in range(2):
                    con[s] |= ct.geom1 in feet[s] or ct.geom2 in feet[s]
        return Phys(qpos=d.qpos.astype(f32), qvel=d.qvel.astype(f32),
                    toe_heel_z=d.site_xpos[ids.toe_heel_sites, 2].astype(f32),
                    pelvis_zz=np.asarray(d.xmat[ids.pelvis].reshape(3, 3)[2, 2], f32),
                    tau=d.qfrc_actuator[loop.qa_v].astype(f32), achilles=d.ten_length[loop.tid].astype(f32),
                    contact=con, sole=d.site_xpos[ids.sole_sites].astype(f32))

    init, pre, post = _jitted_loop(loop, m, setup, controller)
    c = init(robot, phys())
    frames = []
    impact = False  # a step ended since the last recorded frame
    for k in range(setup.n_control):
        ctrl, force, step = pre(c, robot, d.qpos.astype(f32), d.qvel.astype(f32))
        d.ctrl[:] = np.asarray(ctrl, float)
        d.xfrc_applied[:] = 0.0
        d.xfrc_applied[ids.pelvis, :3] = np.asarray(force, float)
        for _ in range(loop.n_sub):
            mujoco.mj_step(m, d)
        c, frame = post(c, step, phys())
        impact = impact or bool(frame.impact)
        frame = dataclasses.replace(frame, impact=np.bool_(impact))
        if (k + 1) % setup.record_every == 0 and setup.record:
            frames.append(frame)
            impact = False
        if stop_at_failure and not bool(c["met"].alive):
            if frames and frames[-1] is not frame and setup.record:
                frames.append(frame)
            break
    met = jax.tree_util.tree_map(np.asarray, c["met"])
    traj = jax.tree_util.tree_map(lambda *a: np.stack([np.asarray(x) for x in a]), *frames) if frames else None
    return met, traj


__all__ = ["SceneIds", "scene_ids", "RobotInputs", "robot_inputs", "stack_inputs", "Setup", "make_setup", "Metrics", "Frame",
           "Phys", "make_rollout", "rollout_mujoco", "CONTACT_DIST", "MIN_AIR_TIME"]
