"""Per-gait certificates of a gait library (`hzd gaits certify LIBRARY`): NLP, closed loop, orbital stability.

    result = certify(library, out=None, only=("nlp", "closed_loop", "stability", "decay"), gaits=None, seconds=20.0)

Certificates (arrays cert_<name> (n_vx, n_vy) in the library file, NaN where not computed; the
settings and a summary in meta["certificates"]; hzd_jax.gaitlib.record.CERT_ARRAYS lists them):
  - nlp: the solver's status, constraint violation and objective (from the build's stats), the build's
    MuJoCo inverse-dynamics residual (stat_dynamics_residual_mujoco: mj_inverse along the solution's
    nodes, hzd_jax.gait.check), and the library coefficients' own inverse-dynamics residual at each
    domain's start (`coefficient_residual`, mj_inverse on the file's x0, ddq, u, lam: computable for any
    library file, including one built elsewhere); smoothness across neighbours (gaitlib.smoothness).
  - closed_loop: every gait walked by the controller at its own speed from its own initial state,
    all in one batched MJX engine run for `seconds`: survived, step-averaged velocity error (the
    `hzd walk` metric: max over the steps ending after 3 s of |step-average pelvis velocity in the
    stride's heading frame - command|, computed in the run by SectionController and checked against
    hzd_jax.sim.metrics.summarize in the tests), output tracking RMS and peak joint torques (engine
    metrics, hzd_jax.sim.metrics.finalize).
  - stability: the eigenvalues of the stride (Poincaré) map at the closed loop's periodic orbit
    (hzd_jax.lab.poincare: the section, the map, its reduced coordinates and why). The orbit's section
    states are the closed-loop run's left- and right-stance states SECTION_STEPS control steps after
    an impact, near its end, recorded on the control grid with the controller's memory (a restart
    from one reproduces the run: cert_restart_residual). Per step: an unforced restart, the nominal
    and 2 x 36 central-difference rollouts with the impact forced at the nominal control step, two
    with it one step earlier / later and the 2 x 36 unforced (the timing term); batched over as many gaits
    as fill a chunk, the file written after each batch (`missing=True` resumes a killed run).
    cert_stability_valid flags a linearization that is not trusted (`trusted`; 0 for a gait that fell).
    A controller that adapts (ff_scale, out_int: `robust`, `robust_push`) has its adaptation memory recorded
    at the section and restored on every restart; it is not perturbed (outside the reduced coordinates).
  - decay: the nonlinear oracle (`decay_rates`): DECAY_DIRS random perturbations of each orbit's left-stance
    section state, the unforced closed loop followed for DECAY_STRIDES strides, all gaits in one batched call;
    cert_decay_rate the per-stride growth (geometric mean), cert_decay_valid 0 where a loop did not reach
    every section. It is reproducible across devices where the stride map's timing term is not.
  - off_grid (`off_grid=N`): N random commands uniform in the grid's box, each walked for `seconds`
    from the nearest gait's initial state in one batched run: survived and velocity error.
With engine="mujoco" the same rollouts run one by one in MuJoCo C (the independent oracle; used by
`check_mujoco=K` to recompute the spectral radius of K gaits and by the tests).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..gaitlib.summary import certified
from ..interface import CONTROL_DT, STEP_TIME, ControlInfo
from ..model import spec
from ..sim.metrics import SETTLE_TIME

#: Velocity error a walking gait must stay within (the issue's target) [m/s].
VELOCITY_TOLERANCE = 0.05
STAGES = ("nlp", "closed_loop", "stability", "decay")
#: Recorded frames per second of the certificate rollouts (only the last frame's section data is read).
RECORD_HZ = 10
#: Length of a one-step stability rollout [s] (a step ends by the time fallback, tau_max = 1, at 0.4 s).
ONE_STEP_SECONDS = 0.5
#: The Poincaré section: this many control steps after the controller's impact (the impact transient over,
#: the new stance foot flat and still, the old one lifted; hzd_jax.lab.poincare). At 40 the fast gaits' new
#: stance foot still pitched and yawed, outside the chart (measured: (1.0, 0.1) radius 8.9 at 40, 0.77 at 120,
#: 0.82 at 200, oracle 0.70-0.74).
SECTION_STEPS = 120
#: Finite-difference step of the stride map (positions [m, rad]; velocities 5x): above the closed loop's jitter
#: (a float32-rounding change of a section state moves the next one by ~5e-3 through the touch-down; at 1e-3
#: the Jacobian was noise: MuJoCo C spectral radius 0.99 against MJX 1.08, top eigenvector not reproduced).
EPS = 1e-2
#: The controller's adaptation states recorded at a section and restored on a restart (not perturbed: outside
#: the reduced coordinates): ff_scale (1) and out_int (one per output); FRESH_MEMORY is a fresh controller's.
MEMORY = 1 + spec.N_OUTPUTS
FRESH_MEMORY = np.r_[1.0, np.zeros(MEMORY - 1)]
#: Validity of a stride-map certificate (cert_stability_valid): the leak of the perturbed images out of the
#: reduced coordinates, the unforced restart residual and the fixed-point residual (reduced coordinates).
LEAK_MAX = 0.25
RESTART_MAX = 0.02
FIXED_POINT_MAX = 0.1
#: The decay oracle (`decay_rates`): random perturbations of this size (in finite-difference steps) along this
#: many directions, followed for this many strides. At 0.3 some perturbed closed loops fell (nonlinear); at 0.05
#: the deviations stay 1-2 orders above the float32 jitter after 6 strides (CPU, 3 gaits).
DECAY_SCALE = 0.05
DECAY_DIRS = 6
DECAY_STRIDES = 6
DECAY_SEED = 0


class CertifyError(ValueError):
    """A certification request that cannot be carried out (bad option, library without solved gaits)."""


def _pytree(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    jax.tree_util.register_dataclass(cls, data_fields=[f.name for f in dataclasses.fields(cls)], meta_fields=[])
    return cls


@_pytree
class SectionParams:
    """Per-robot params of SectionController: inner (the walking controller's Params); the controller state
    to start from (a section state's controller part): stance_right () bool, v_last (2,) [m/s], v_mean (2,)
    [m/s] the mean of the step's velocity samples so far, v_int (2,) [m], n_start () int32 control steps
    since the step's impact (0: a fresh step); memory (MEMORY,) the adaptation states (ff_scale, out_int; a
    fresh controller's: 1, 0); n_cap () int32: the section states after the impacts n_cap, n_cap + 1, ...
    are recorded (n_start > 0 counts the start as impact 0)."""

    inner: object
    stance_right: jax.Array
    v_last: jax.Array
    v_mean: jax.Array
    v_int: jax.Array
    memory: jax.Array
    n_start: jax.Array
    n_cap: jax.Array


@_pytree
class SectionState:
    inner: object
    g_prev: jax.Array     # () guard at the previous control step
    n_imp: jax.Array      # () int32 impacts so far
    k_imp: jax.Array      # () int32 control step of the last impact
    ev_last: jax.Array    # () bool: the last impact came from the foot-height guard (False: time fallback)
    tau_last: jax.Array   # () guard crossing's continuous time of the last impact minus its control step [steps]
    cap_x: jax.Array      # (n_caps, 45) section states
    cap_c: jax.Array      # (n_caps, 6) v_bar_{k-1}, v_mean, v_int there
    cap_m: jax.Array      # (n_caps, MEMORY) the adaptation states there (restored on a restart, not perturbed)
    cap_event: jax.Array  # (n_caps,) bool: ev_last of the impact before each section state
    cap_tau: jax.Array    # (n_caps,) tau_last of the impact before each section state
    cap_k: jax.Array      # (n_caps,) int32 control step of each section state (-1: not reached)
    p_start: jax.Array    # (2,) pelvis xy at the current step's start
    s_prev: jax.Array     # (2,) sum of (cos, sin) of the pelvis yaw over the previous step
    s_cur: jax.Array      # (2,) ... over the current step
    k_start: jax.Array    # () int32 control step of the current step's start (-1: before the first impact)
    verr_max: jax.Array   # () max step velocity error over the judged steps [m/s]
    n_judged: jax.Array   # () int32


@dataclasses.dataclass(frozen=True, eq=False)
class SectionController:
    """The walking controller (hzd_jax.control.lab_adapter.LabWalkingController's), started from a given
    controller state, recording the closed loop's section states (SECTION_STEPS control steps after an
    impact, on the control grid: the observation and the controller's memory before that step's update)
    and the step-averaged velocity error in its state; ControlInfo.extra carries them (the engine records
    the last frame). n_caps: how many section states are recorded."""

    lab: object  # LabWalkingController
    n_caps: int = 3
    output_names: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "output_names", self.lab.output_names)

    def _guard(self, params, qpos, stance_right):
        from ..control.nominal import select

        kl, kr = self.lab.walking.nominal.kinematics_both(qpos)
        k = select(stance_right, kr, kl)
        return k.foot_low_sw - k.foot_low_st - params.inner.impact_height

    def init(self, params: SectionParams, obs):
        w = self.lab.walking
        inner = w.init(params.inner, obs, stance_right=params.stance_right, v_last=params.v_last)
        dt = obs.qpos.dtype
        n0 = params.n_start.astype(dt)
        inner = dataclasses.replace(inner, v_int=jnp.asarray(params.v_int, inner.v_int.dtype),
                                    ff_scale=params.memory[0].astype(inner.ff_scale.dtype),
                                    out_int=params.memory[1:].astype(inner.out_int.dtype),
                                    t_impact=jnp.asarray(obs.time, dt) - n0 * CONTROL_DT,
                                    v_sum=(params.v_mean * n0).astype(inner.v_sum.dtype),
                                    n_samples=n0.astype(inner.n_samples.dtype),
                                    command=jnp.asarray(obs.command, inner.command.dtype))  # the filter's state
        x = jnp.concatenate([obs.qpos, obs.qvel])
        nc = self.n_caps
        return SectionState(inner=inner, g_prev=self._guard(params, obs.qpos, params.stance_right).astype(dt),
                            n_imp=jnp.zeros((), jnp.int32), k_imp=-params.n_start.astype(jnp.int32),
                            ev_last=jnp.zeros((), bool), tau_last=jnp.zeros((), dt),
                            cap_x=jnp.tile(x[None], (nc, 1)), cap_c=jnp.zeros((nc, 6), dt),
                            cap_m=jnp.zeros((nc, MEMORY), dt),
                            cap_event=jnp.zeros(nc, bool), cap_tau=jnp.zeros(nc, dt),
                            cap_k=jnp.full(nc, -1, jnp.int32), p_start=obs.qpos[:2], s_prev=jnp.zeros(2, dt),
                            s_cur=jnp.zeros(2, dt), k_start=jnp.asarray(-1, jnp.int32),
                            verr_max=jnp.zeros((), dt), n_judged=jnp.zeros((), jnp.int32))

    def step(self, params: SectionParams, st: SectionState, obs):
        dt = obs.qpos.dtype
        k = jnp.round(obs.time / CONTROL_DT).astype(jnp.int32)
        # the section state: this control step's observation and the controller's memory before its update
        x = jnp.concatenate([obs.qpos, obs.qvel])
        v_mean = st.inner.v_sum / jnp.maximum(st.inner.n_samples, 1.0)
        c = jnp.concatenate([st.inner.v_last, v_mean, st.inner.v_int]).astype(dt)
        at = (k - st.k_imp == SECTION_STEPS) & (st.n_imp >= params.n_cap)
        hit = at & (st.n_imp - params.n_cap == jnp.arange(self.n_caps))  # (n_caps,)
        cap_x = jnp.where(hit[:, None], x[None], st.cap_x)
        cap_c = jnp.where(hit[:, None], c[None], st.cap_c)
        mem = jnp.concatenate([st.inner.ff_scale[None], st.inner.out_int]).astype(dt)
        cap_m = jnp.where(hit[:, None], mem[None], st.cap_m)
        cap_event = jnp.where(hit, st.ev_last, st.cap_event)
        cap_tau = jnp.where(hit, st.tau_last, st.cap_tau)
        cap_k = jnp.where(hit, k, st.cap_k)
        # the step machine, and the guard (with the stance before this step's update) at this step
        g = self._guard(params, obs.qpos, st.inner.stance_right).astype(dt)
        p = params.inner.replace(command=jnp.asarray(obs.command, params.inner.kp.dtype))
        ctrl, inner, info = self.lab.walking.step(p, st.inner, obs, self.lab.library)
        imp = info.impact
        # continuous crossing time of g = 0, linear between this step and the previous one (a smooth function of
        # the state, also for an impact forced by the time fallback): -1 < tau <= 0 for a guard impact
        den = st.g_prev - g
        tau_cross = jnp.where(jnp.abs(den) > 1e-9, st.g_prev / jnp.where(jnp.abs(den) > 1e-9, den, 1.0), 1.0) - 1.0
        n_imp = st.n_imp + imp.astype(jnp.int32)
        # step-averaged velocity (hzd_jax.sim.metrics.step_velocities): pelvis displacement over a step in the
        # frame of the circular-mean yaw over it and the step before it, judged for steps ending after SETTLE_TIME
        q = obs.qpos
        yaw = jnp.arctan2(2 * (q[3] * q[6] + q[4] * q[5]), 1 - 2 * (q[5] ** 2 + q[6] ** 2))
        s_cur = st.s_cur + jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
        done = imp & (st.k_start >= 0)
        ssum = st.s_prev + st.s_cur
        psi = jnp.arctan2(ssum[1], ssum[0])
        dp = q[:2] - st.p_start
        T = jnp.maximum(k - st.k_start, 1).astype(dt) * CONTROL_DT
        v = jnp.stack([jnp.cos(psi) * dp[0] + jnp.sin(psi) * dp[1], -jnp.sin(psi) * dp[0] + jnp.cos(psi) * dp[1]]) / T
        err = jnp.linalg.norm(v - obs.command)
        judged = done & (k.astype(dt) * CONTROL_DT > SETTLE_TIME) & jnp.isfinite(err)
        new = SectionState(
            inner=inner, g_prev=g, n_imp=n_imp, k_imp=jnp.where(imp, k, st.k_imp),
            ev_last=jnp.where(imp, g <= 0.0, st.ev_last), tau_last=jnp.where(imp, tau_cross, st.tau_last),
            cap_x=cap_x, cap_c=cap_c, cap_m=cap_m, cap_event=cap_event, cap_tau=cap_tau, cap_k=cap_k,
            p_start=jnp.where(imp, q[:2], st.p_start), s_prev=jnp.where(imp, st.s_cur, st.s_prev),
            s_cur=jnp.where(imp, jnp.zeros(2, dt), s_cur), k_start=jnp.where(imp, k, st.k_start),
            verr_max=jnp.where(judged, jnp.maximum(st.verr_max, err), st.verr_max),
            n_judged=st.n_judged + judged.astype(jnp.int32))
        extra = dict(cap_x=cap_x, cap_c=cap_c, cap_m=cap_m, cap_event=cap_event, cap_tau=cap_tau, cap_k=cap_k, n_imp=n_imp,
                     verr_max=new.verr_max, n_judged=new.n_judged)
        return ctrl, new, ControlInfo(tracking_error=info.y, phase=jnp.clip(info.tau, 0.0, 1.0), impact=imp,
                                      extra=extra)


# ------------------------------------------------------------------ batched rollouts
@dataclasses.dataclass
class Runner:
    """Rollouts of SectionController on flat ground, MJX batched (chunked, one compile per duration) or
    MuJoCo C one by one; the walking controller's parameters are a preset's (PRESETS) with a parameter file's
    on top, as in `hzd walk`."""

    library: str
    engine: str = "mjx"
    chunk: int = 4096
    n_caps: int = 3
    preset: str = "paper"
    params_file: str | None = None

    def __post_init__(self):
        from ..control.lab_adapter import make_walking_spec
        from ..lab.sweep import setup_jax
        from ..model import assets
        from ..sim import engine as eng

        setup_jax()
        if self.engine not in ("mjx", "mujoco"):
            raise CertifyError(f"engine must be mjx or mujoco, got {self.engine!r}")
        self.m = assets.load_model("flat")
        from .config import controller_schema
        from .controller import apply_overrides, preset_and_file

        ws = make_walking_spec(self.m, self.library, model_hash=assets.file_hash())
        params = apply_overrides(ws.params, controller_schema("walking"),
                                 *preset_and_file(self.preset, self.params_file, "--preset"))
        self.spec = dataclasses.replace(ws, params=params)
        self.ctl = SectionController(self.spec.controller, self.n_caps)
        self.ids = eng.scene_ids(self.m)
        self.mass = float(self.m.body_mass[self.ids.robot_bodies].sum())
        self._compiled, self._setups, self._clipped = {}, {}, {}
        self._inner = jax.tree_util.tree_map(np.asarray, self.spec.params)  # host leaves: `params` builds thousands
        self.timing = {"compile_seconds": 0.0, "run_seconds": 0.0}

    @property
    def controller(self) -> dict:
        """The controller record stored with each certificate it produced: preset and parameter file."""
        return {"preset": self.preset, "params_file": None if self.params_file is None else str(self.params_file)}

    def params(self, command, stance_right=False, v_last=None, v_int=(0.0, 0.0), v_mean=(0.0, 0.0), n_start=0,
               n_cap=10 ** 6, impact_after: int | None = None, memory=None) -> SectionParams:
        """SectionParams of one robot. impact_after = M: the step's impact forced at the M-th control step after
        the start (the time fallback tau_max set to it, the foot-height guard off: impact_tau_min out of reach);
        memory: the adaptation states to start from (default a fresh controller's)."""
        from ..control.gaits import clip_to_grid

        dt = self._inner.kp.dtype
        if v_last is None:
            key = tuple(float(c) for c in command)
            if key not in self._clipped:
                self._clipped[key] = np.asarray(clip_to_grid(self.ctl.lab.library, jnp.asarray(command, dt)))
            vl = self._clipped[key]
        else:
            vl = np.asarray(v_last, dt)
        inner = self._inner
        if impact_after is not None:
            T = self.ctl.lab.walking.step_time
            inner = inner.replace(tau_max=np.asarray((int(n_start) + int(impact_after)) * CONTROL_DT / T, dt),
                                  impact_tau_min=np.asarray(1e3, dt))
        mem = FRESH_MEMORY if memory is None else memory
        return SectionParams(inner=inner, stance_right=np.asarray(bool(stance_right)), v_last=vl,
                             v_mean=np.asarray(v_mean, dt), v_int=np.asarray(v_int, dt), memory=np.asarray(mem, dt),
                             n_start=np.asarray(int(n_start), np.int32), n_cap=np.asarray(int(n_cap), np.int32))

    def run(self, seconds: float, starts, params, commands, width: int | None = None) -> tuple[dict, dict]:
        """(finalized engine metrics {column: (n,)}, section data {key: (n, ...)}) of n robots: starts
        [(qpos, qvel)], params [SectionParams], commands (n, 2) [m/s]. MJX runs them in calls of
        width robots (default min(chunk, n)), the last one padded: one compiled shape per width."""
        from ..sim import engine as eng
        from ..sim.metrics import finalize

        if seconds not in self._setups:  # one Setup object per duration: MuJoCo C's jitted loop is cached on it
            self._setups[seconds] = eng.make_setup(self.m, self.ids, seconds, RECORD_HZ, record_extra=True)
        setup = self._setups[seconds]
        robots = [eng.robot_inputs(p, c, self.mass) for p, c in zip(params, np.asarray(commands, float))]
        n = len(robots)
        if n == 0:
            return {}, {}
        if self.engine == "mujoco":
            mets, exs = [], []
            for r, (q, qd) in zip(robots, starts):
                met, traj = eng.rollout_mujoco(self.m, setup, self.ctl, r, q, qd)
                mets.append({k: np.asarray(v) for k, v in dataclasses.asdict(met).items()})
                exs.append(jax.tree_util.tree_map(lambda a: np.asarray(a)[-1], traj.extra))
            met = {k: np.stack([x[k] for x in mets]) for k in mets[0]}
            ex = {k: np.stack([x[k] for x in exs]) for k in exs[0]}
        else:
            met, ex = self._run_mjx(setup, seconds, starts, robots, width)
        return finalize(met, seconds, np.full(n, self.mass)), ex

    def _run_mjx(self, setup, seconds, starts, robots, width=None):
        import mujoco
        from mujoco import mjx

        from ..sim import engine as eng

        n = len(robots)
        size = min(self.chunk, n) if width is None else int(width)
        key = (round(seconds / CONTROL_DT), size)
        d = mujoco.MjData(self.m)
        mujoco.mj_forward(self.m, d)
        mx, dx = mjx.put_model(self.m), mjx.put_data(self.m, d)
        fdt = dx.qpos.dtype
        mets, exs = [], []
        for a in range(0, n, size):
            idx = list(range(a, min(a + size, n)))
            idx += [idx[-1]] * (size - len(idx))  # pad the last chunk: one compiled shape
            dxb = jax.vmap(lambda q, v: dx.replace(qpos=q, qvel=v))(
                jnp.asarray(np.stack([starts[i][0] for i in idx]), fdt), jnp.asarray(np.stack([starts[i][1] for i in idx]), fdt))
            rb = eng.stack_inputs([robots[i] for i in idx])
            t0 = time.perf_counter()
            if key not in self._compiled:
                self._compiled[key] = jax.jit(jax.vmap(eng.make_rollout(self.m, setup, self.ctl),
                                                       in_axes=(None, 0, 0))).lower(mx, dxb, rb).compile()
            t1 = time.perf_counter()
            met, traj = jax.tree_util.tree_map(np.asarray, jax.block_until_ready(self._compiled[key](mx, dxb, rb)))
            self.timing["compile_seconds"] += t1 - t0
            self.timing["run_seconds"] += time.perf_counter() - t1
            k = min(a + size, n) - a
            mets.append({f: np.asarray(v)[:k] for f, v in dataclasses.asdict(met).items()})
            exs.append({f: np.asarray(v)[:k, -1] for f, v in traj.extra.items()})
        return ({f: np.concatenate([x[f] for x in mets]) for f in mets[0]},
                {f: np.concatenate([x[f] for x in exs]) for f in exs[0]})


def capture_index(seconds: float) -> int:
    """The impact n_cap (even: into a left-stance step) whose steps n_cap .. n_cap + 2 all end within
    `seconds` of a run started at a left-stance step start (a step lasts at most STEP_TIME)."""
    n_min = int(np.floor(seconds / STEP_TIME - 0.5))
    n_cap = 2 * ((n_min - 2) // 2)
    if n_cap < 2:
        raise CertifyError(f"--seconds {seconds}: too short to reach the orbit's step starts (at least "
                           f"{5 * STEP_TIME:.1f} s)")
    return n_cap


# ------------------------------------------------------------------ stages
def closed_loop(runner: Runner, cells, commands, starts, seconds: float) -> dict:
    """Every gait of `cells` walked at its command from its start, one batched run. Returns per-gait arrays
    (n,): survived, velocity_error, out_rmse, tau_peak, walks (survived and velocity_error <= 0.05), the
    section states after the impacts n_cap .. n_cap + 2 (cap_x (n, 3, 45), cap_c (n, 3, 6), cap_event, cap_tau,
    cap_k; `sections_of`), n_imp and the engine columns."""
    n_cap = capture_index(seconds)
    params = [runner.params(c, n_cap=n_cap) for c in commands]
    cols, ex = runner.run(seconds, starts, params, commands)
    verr = np.where(cols["survived"] & (ex["n_judged"] > 0), ex["verr_max"], np.nan)
    return {"cells": list(cells), "survived": cols["survived"], "velocity_error": verr,
            "walks": cols["survived"] & (np.nan_to_num(verr, nan=np.inf) <= VELOCITY_TOLERANCE),
            "out_rmse": cols["out_rmse"], "tau_peak": cols["tau_peak"], "cause": cols["cause"],
            "columns": cols, "n_cap": n_cap, **ex}


def stability(runner: Runner, orbits: list, eps_scale: float = None, dims: int | None = None,
              width: int | None = None) -> list[dict]:
    """The stride map's spectrum at each orbit of `orbits`: a list of (sections, command), sections the
    closed loop's section states of one gait (`sections_of`: a left-stance one, the next right-stance one,
    the next left-stance one). Per step (left, right): an unforced restart (the restart residual), the
    nominal and 2 x 36 central-difference rollouts with the impact forced at the nominal control step, and
    (for a step ended by the guard) two with it forced one step earlier / later and the 2 x 36 perturbed
    ones unforced (their guard crossing times: hzd_jax.lab.poincare's timing term), all of all orbits in
    one batched call. dims < 36 restricts the differences to the
    first dims coordinates of each chart (a sub-block of the map: a test of the machinery only)."""
    from .poincare import (Chart, crossing_gradient, default_eps, jacobian, perturbations, stride_spectrum,
                           timing_jacobian)

    eps_scale = EPS if eps_scale is None else eps_scale
    m = runner.m
    jobs, starts, params, cmds = [], [], [], []

    def add(z, cmd, side, **kw):
        q, qd, c = z
        starts.append((q, qd))
        params.append(runner.params(cmd, stance_right=side == "right", v_last=c[:2], v_mean=c[2:4], v_int=c[4:],
                                    n_start=SECTION_STEPS, n_cap=1, **kw))
        cmds.append(cmd)

    for g, (secs, cmd) in enumerate(orbits):
        for i, side in enumerate(("left", "right")):
            z, z_next = secs[i], secs[i + 1]
            M = int(z_next["k"]) - SECTION_STEPS - int(z["k"])
            timed = bool(z_next["event"])
            ch = Chart.at(m, side, z["q"], z["qd"], z["c"])
            pts = [(ch.q, ch.qd, ch.c)] + perturbations(ch, default_eps(ch, eps_scale), dims)
            mem = z.get("m")
            add((z["q"], z["qd"], z["c"]), cmd, side, memory=mem)  # unforced restart from the recorded state itself
            for pt in pts:
                add(pt, cmd, side, impact_after=M, memory=mem)
            for dm in ((-1, 1) if timed else ()):
                add(pts[0], cmd, side, impact_after=M + dm, memory=mem)
            for pt in (pts[1:] if timed else ()):  # the plain closed loop: where the guard really crosses
                add(pt, cmd, side, memory=mem)
            jobs.append((g, side, ch, pts, z_next, timed))
    count = {}
    for g, _, _, pts, _, timed in jobs:
        count[g] = count.get(g, 0) + _rows(len(pts), timed)
    cols, ex = runner.run(ONE_STEP_SECONDS, starts, params, cmds, width)
    charts = {(g, side): ch for g, side, ch, _, _, _ in jobs}
    per, row = {}, 0
    for g, side, ch, pts, z_next, timed in jobs:
        n_rows = _rows(len(pts), timed)
        sl = slice(row, row + n_rows)
        row += n_rows
        # outputs in the chart of the next section of the stride: left step -> right chart, right step -> the
        # left chart (the same as the left step's input: J_right @ J_left maps the left chart to itself)
        nxt = charts[(g, "right" if side == "left" else "left")]
        ok = cols["survived"][sl] & (ex["cap_k"][sl, 0] >= 0)
        outs = [nxt.split(x[:23], x[23:], cc) for x, cc in zip(ex["cap_x"][sl, 0], ex["cap_c"][sl, 0])]
        c_out = np.array([a for a, _, _ in outs])
        tau = np.asarray(ex["cap_tau"][sl, 0], float)
        c_in = np.array([ch.coords(*p)[0] for p in pts[1:]])
        ref, _ = nxt.coords(z_next["q"], z_next["qd"], z_next["c"])
        P = slice(2, 1 + len(pts))  # the perturbed rollouts, impact forced at M
        F = 1 + len(pts)  # the two with the impact forced at M -/+ 1, then the plain closed loop's
        J_fixed = jacobian(c_in, c_out[P])
        n = J_fixed.shape[1]
        d = dict(J_fixed=J_fixed, J_plain=None, dtau_forced=np.zeros(n), timing_events=1.0)
        if timed:
            U = slice(F + 2, n_rows)
            # the guard crossing's continuous time [control steps] where the perturbed closed loop really
            # crosses (interpolated between the two control steps around its own impact)
            t_cross = (ex["cap_k"][U, 0] - SECTION_STEPS + tau[U]).astype(float)
            dtau = crossing_gradient(c_in, t_cross, ex["cap_event"][U, 0], ch.coords(*pts[0])[0], M + z_next["tau"])
            J = timing_jacobian(J_fixed, dtau, c_out[F], c_out[F + 1])
            d.update(J_plain=jacobian(c_in, c_out[U]), dtau_forced=jacobian(c_in, tau[P, None])[0],
                     timing_events=float(np.mean(ex["cap_event"][U, 0])),
                     dz_dM=0.5 * (c_out[F + 1] - c_out[F]))
        else:
            dtau, J = np.zeros(n), J_fixed
        out_n, tot_n = np.array([o for _, o, _ in outs[2:F]]), np.array([t for _, _, t in outs[2:F]])
        per[(g, side)] = dict(ok=bool(ok.all()), J=J, dtau=dtau,
                              leak=float(np.sqrt((out_n ** 2).sum() / max((tot_n ** 2).sum(), 1e-300))),
                              leaks=np.array([o / t if t > 0 else 0.0 for _, o, t in outs]),
                              restart=float(np.linalg.norm(c_out[0] - ref)),
                              forced=float(np.linalg.norm(c_out[1] - ref)), events=float(timed), **d)
    out = []
    for g, (secs, _) in enumerate(orbits):
        L, R = per[(g, "left")], per[(g, "right")]
        n = L["J"].shape[1]
        sp = stride_spectrum(L["J"][:n], R["J"][:n])
        sp_fixed = stride_spectrum(L["J_fixed"][:n], R["J_fixed"][:n])
        plain = L["J_plain"] is not None and R["J_plain"] is not None
        sp_plain = stride_spectrum(L["J_plain"][:n], R["J_plain"][:n]) if plain else {"spectral_radius": np.nan}
        fp, _ = charts[(g, "left")].coords(secs[2]["q"], secs[2]["qd"], secs[2]["c"])
        out.append({"spectral_radius": sp["spectral_radius"], "eigenvalues": sp["eigenvalues"],
                    "spectral_radius_fixed_timing": sp_fixed["spectral_radius"],
                    "spectral_radius_plain": sp_plain["spectral_radius"],
                    "timing_events": min(L["timing_events"], R["timing_events"]),
                    "valid": L["ok"] and R["ok"], "leak": max(L["leak"], R["leak"]),
                    "restart_residual": max(L["restart"], R["restart"]),
                    "forced_restart_residual": max(L["forced"], R["forced"]),
                    "fixed_point_residual": float(np.linalg.norm(fp)),
                    "guard_events": 0.5 * (L["events"] + R["events"]), "dim": n, "rollouts": count[g],
                    "J_left": L["J"], "J_right": R["J"], "steps": {"left": L, "right": R}})
    return out


def _rows(n_pts: int, timed: bool) -> int:
    """One-step rollouts per step of `stability`: the unforced restart, the n_pts forced at M (nominal and
    perturbed), and for a guard impact two forced at M -/+ 1 and the n_pts - 1 perturbed unforced."""
    return 1 + n_pts + ((2 + n_pts - 1) if timed else 0)


def trusted(s: dict) -> bool:
    """Whether a `stability` result's linearization is trusted: its rollouts valid, leak <= LEAK_MAX, restart
    residual <= RESTART_MAX and fixed-point residual <= FIXED_POINT_MAX. (Perturbed closed loops whose impact came
    from the time fallback enter the timing term as `poincare.crossing_gradient` says; their share is
    `timing_events`.)"""
    return bool(s["valid"] and s["leak"] <= LEAK_MAX
                and s["restart_residual"] <= RESTART_MAX and s["fixed_point_residual"] <= FIXED_POINT_MAX)


def sections_of(cl: dict) -> list:
    """The recorded section states of each gait of a closed_loop result: per gait a list of dicts q (23,),
    qd (22,), c (6,) (v_bar_{k-1}, v_mean, v_int), m (MEMORY,) the adaptation states, k (control step), event
    (the impact before it came from the guard), tau (its guard crossing's time minus its control step) (left
    stance first)."""
    out = []
    for i in range(len(cl["cells"])):
        out.append([dict(q=cl["cap_x"][i, s, :23].astype(float), qd=cl["cap_x"][i, s, 23:].astype(float),
                         c=cl["cap_c"][i, s].astype(float), m=cl["cap_m"][i, s].astype(float), k=int(cl["cap_k"][i, s]),
                         event=bool(cl["cap_event"][i, s]), tau=float(cl["cap_tau"][i, s]))
                    for s in range(cl["cap_x"].shape[1])])
    return out


def perturbation_decay(runner: Runner, section: dict, command, side: str = "left", scale: float = 0.02,
                       n_dirs: int = 4, seed: int = 0) -> dict:
    """The sanity oracle of the stride map's spectral radius at one orbit: `decay_rates` of [(section, command)]."""
    return decay_rates(runner, [(section, command)], side, scale, n_dirs, seed)[0]


def decay_rates(runner: Runner, items: list, side: str = "left", scale: float = DECAY_SCALE, n_dirs: int = DECAY_DIRS,
                seed: int = DECAY_SEED, width: int | None = None) -> list[dict]:
    """The nonlinear oracle of orbital stability, per (section, command) of `items`, all in one batched call: the
    closed loop restarted (unforced) from the section state and from n_dirs random perturbations of it (size
    `scale` in reduced coordinates, each coordinate scaled by poincare.default_eps), the section states of
    runner.n_caps steps recorded, and the deviation from the unperturbed run measured in the start's chart at
    every second section (one per stride). Per item: dev (n_dirs, n_strides), the fitted per-stride decay
    rate (geometric mean of the ratio of successive deviations, over the strides above the first; NaN unless
    every rollout reached every section) and ok."""
    from .poincare import Chart, default_eps

    dirs = None  # the same directions for every item (a gait's result does not depend on the batch)
    starts, params, cmds, charts = [], [], [], []
    for section, command in items:
        ch = Chart.at(runner.m, side, section["q"], section["qd"], section["c"])
        e = default_eps(ch, 1.0)
        dirs = np.random.default_rng(seed).normal(size=(n_dirs, ch.dim)) if dirs is None else dirs
        pts = [(ch.q, ch.qd, ch.c)] + [ch.point(scale * e * d / np.linalg.norm(d)) for d in dirs]
        starts += [(q, qd) for q, qd, _ in pts]
        params += [runner.params(command, stance_right=side == "right", v_last=c[:2], v_mean=c[2:4], v_int=c[4:],
                                 n_start=SECTION_STEPS, n_cap=1, memory=section.get("m")) for _, _, c in pts]
        cmds += [command] * len(pts)
        charts.append((ch, e))
    cols, ex = runner.run((runner.n_caps + 1) * STEP_TIME, starts, params, cmds, width)
    idx = list(range(1, runner.n_caps, 2))  # sections of the start's stance, one per stride
    out = []
    for g, (ch, e) in enumerate(charts):
        rows = list(range(g * (n_dirs + 1), (g + 1) * (n_dirs + 1)))
        x, c = ex["cap_x"][rows], ex["cap_c"][rows]
        base = [ch.coords(x[0, s][:23], x[0, s][23:], c[0, s])[0] for s in idx]
        dev = np.array([[np.linalg.norm((ch.coords(x[r, s][:23], x[r, s][23:], c[r, s])[0] - base[j]) / e)
                         for j, s in enumerate(idx)] for r in range(1, n_dirs + 1)])
        ok = bool(cols["survived"][rows].all() and (ex["cap_k"][rows][:, idx] >= 0).all())
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = float(np.exp(np.mean(np.log(dev[:, 1:] / dev[:, :-1])))) if ok else float("nan")
        out.append({"dev": dev, "rate": rate, "ok": ok})
    return out


def coefficient_residual(m, arrays: dict, i: int, j: int) -> float:
    """Inverse-dynamics consistency of the library's coefficients of gait (i, j) at each domain's start
    (tau = 0, where the file holds the full state x0): MuJoCo C's mj_inverse (constraints off) of
    (x0, qacc = ddq(0)) minus J^T lam(0) (stance sole 5, rods 2, from MuJoCo's Jacobians) against B u(0),
    over the rows that the file's lam covers (all but the swing springs, held by a force the file does
    not store). Returned like hzd_jax.gait.check.dynamics_residual_mujoco: the worst of |u_mujoco - u|
    / motor limit (actuated rows) and |residual| / (gear x limit of the hip pitch) (unactuated rows).
    Includes the ddq Bézier regression's error at tau = 0 (stat_regression_error_ddq)."""
    import mujoco

    from ..gait.check import _sole_jacobian
    from ..gaitlib import bezier
    from ..model.mjutil import tendon_jacobian

    d = mujoco.MjData(m)
    saved = m.opt.disableflags
    m.opt.disableflags = saved | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    tids = [m.tendon(f"{s}_achilles").id for s in spec.SIDES]
    act = list(spec.ACTUATED_QVEL)
    B = np.zeros((m.nv, m.nu))
    B[act, range(m.nu)] = m.actuator_gear[:, 0]
    lim = m.actuator_ctrlrange[:, 1]
    worst = 0.0
    try:
        for dom, side in enumerate(spec.SIDES):
            x0 = np.asarray(arrays["x0"][i, j, dom], float)
            d.qpos[:], d.qvel[:] = x0[:m.nq], x0[m.nq:]
            d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
            d.qacc[:] = bezier.evaluate(np.asarray(arrays["ddq"][i, j, dom], float), 0.0)
            u = bezier.evaluate(np.asarray(arrays["u"][i, j, dom], float), 0.0)
            lam = bezier.evaluate(np.asarray(arrays["lam"][i, j, dom], float), 0.0)
            mujoco.mj_inverse(m, d)
            J = np.vstack([tendon_jacobian(m, d)[tids], _sole_jacobian(m, d, side)])  # lam order: rods, sole
            tau_act = d.qfrc_inverse - J.T @ lam
            u_mj = np.linalg.lstsq(B, tau_act, rcond=None)[0]
            un = tau_act - B @ u
            un[act] = 0.0
            un[list(spec.SPRING_QVEL[spec.other(side)])] = 0.0
            worst = max(worst, float(np.abs((u_mj - u) / lim).max()),
                        float(np.abs(un).max() / (m.actuator_gear[2, 0] * lim[2])))
    finally:
        m.opt.disableflags = saved
    return worst


# ------------------------------------------------------------------ the command
def _select(solved: np.ndarray, n: int | None) -> list[tuple[int, int]]:
    cells = [(int(i), int(j)) for i, j in zip(*np.nonzero(solved))]
    if n is None or n >= len(cells):
        return cells
    if n < 1:
        raise CertifyError(f"--gaits: expected a positive integer, got {n}")
    pick = np.unique(np.round(np.linspace(0, len(cells) - 1, n)).astype(int))
    return [cells[k] for k in pick]


#: The array whose entry says a gait's stage was certified (`missing`: the gaits without it).
DONE_ARRAY = {"nlp": "cert_id_residual_coef", "closed_loop": "cert_survived", "stability": "cert_stability_valid",
              "decay": "cert_decay_valid"}
#: A stage's arrays and the settings its record must share with the file's to be merged into it.
STAGE_ARRAYS = {"closed_loop": ("cert_survived", "cert_velocity_error", "cert_output_rms", "cert_tau_peak"),
                "stability": ("cert_spectral_radius", "cert_stability_valid", "cert_fixed_point_residual",
                              "cert_poincare_leak", "cert_restart_residual", "cert_spectral_radius_fixed_timing",
                              "cert_spectral_radius_plain"),
                "decay": ("cert_decay_rate", "cert_decay_valid")}
STAGE_SETTINGS = {"closed_loop": ("controller", "seconds", "velocity_tolerance"),
                  "stability": ("controller", "orbit_seconds", "section", "coordinates", "eps"),
                  "decay": ("controller", "orbit_seconds", "section", "scale", "directions", "strides", "seed")}


def _device() -> str:
    """'<device kind> x<count>' of the default backend, e.g. 'NVIDIA H100 80GB HBM3 x1', 'cpu x1'."""
    d = jax.devices()[0]
    return f"{getattr(d, 'device_kind', '') or d.platform} x{jax.device_count()}"


def certify(library, out=None, only=STAGES, gaits: int | None = None, seconds: float = 20.0,
            off_grid: int = 0, off_grid_seed: int = 0, eps: float = EPS, dims: int | None = None,
            engine: str = "mjx", chunk: int = 4096, check_mujoco: int = 0, missing: bool = False,
            progress=None, command: str | None = None, preset: str = "paper", params_file: str | None = None) -> dict:
    """(Re)compute the certificates `only` (a subset of STAGES) of the gaits of library (all solved, or
    `gaits` of them spread over the grid; missing: only among those without one of the stages' certificates)
    and write the library with them to `out` (default: in place), atomically, after the closed loop and after
    each batch of the stability stage (a killed run keeps what it finished; `missing` resumes it). Certificates
    not recomputed are kept when their settings (STAGE_SETTINGS: controller, durations, eps) match this run's,
    and cleared otherwise: a stage's record in meta describes all of its arrays. off_grid > 0 adds the off-grid
    check; check_mujoco = K recomputes the spectral radius of K of the gaits with MuJoCo C. The controller is
    the walking controller with the preset `preset` and the parameter file `params_file`. Returns the summary."""
    from ..gaitlib.record import CERT_ARRAYS, atomic_savez, load_library_arrays
    from ..gaitlib.smoothness import smoothness
    from ..gaitbuild.build import code_version

    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    only = tuple(only)
    bad = [s for s in only if s not in STAGES]
    if bad:
        raise CertifyError(f"--only: unknown stage(s) {bad}; expected a subset of {list(STAGES)}")
    asked = only
    # the orbit's section states come from a closed-loop run; its certificate is stored only when asked for (the
    # file's may be another controller's)
    keep_closed_loop = "closed_loop" in only
    if ("stability" in only or "decay" in only) and not keep_closed_loop:
        only = only + ("closed_loop",)
    if not seconds > 0:
        raise CertifyError(f"--seconds must be positive, got {seconds}")
    library = Path(library)
    arrays, meta = load_library_arrays(library)
    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    solved = np.asarray(arrays["solved"], bool)
    if not solved.any():
        raise CertifyError(f"{library}: no solved gait to certify")
    shape = solved.shape
    cert = {k: np.asarray(arrays[k]) for k in CERT_ARRAYS if k in arrays}
    cmeta = dict((meta.get("certificates") or {}))
    todo = solved.copy()
    if missing:
        todo &= ~np.logical_and.reduce([_done(cert, st, shape) for st in asked])
    cells = _select(todo, gaits) if todo.any() else []
    dest = Path(out) if out else library
    summary = {"library": str(library), "gaits": len(cells), "seconds": seconds,
               "stages": [s for s in only if s != "closed_loop" or keep_closed_loop]}
    run_rec = {"date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "command": command, "gaits": len(cells),
               "device": _device()}

    def put(name, values, at=None, dtype=float):
        a = cert.get(name)
        if a is None or a.shape != shape:
            a = np.full(shape, np.nan) if dtype is float else np.full(shape, "", dtype=object)
        a = np.array(a, dtype=float if dtype is float else object)
        for (i, j), v in zip(cells if at is None else at, values):
            a[i, j] = v
        cert[name] = a if dtype is float else a.astype(str)

    def adopt(stage, rec):
        """Merge this run's record of `stage` into the file's: the same settings keep the other gaits'
        certificates (and the run list), other settings clear them (--missing: an error)."""
        old = cmeta.get(stage)
        same = old is not None and all(old.get(k) == rec.get(k) for k in STAGE_SETTINGS[stage])
        if old is not None and not same:
            if missing:
                diff = {k: (old.get(k), rec.get(k)) for k in STAGE_SETTINGS[stage] if old.get(k) != rec.get(k)}
                raise CertifyError(f"--missing: the file's {stage} certificates were computed with other settings "
                                   f"(file, this run: {diff}); certify them all again without --missing")
            mine = np.zeros(shape, bool)
            for i, j in cells:
                mine[i, j] = True
            for name in STAGE_ARRAYS[stage]:
                if name in cert and cert[name].shape == shape:
                    cert[name] = np.where(mine, np.asarray(cert[name], float), np.nan)
            say(f"{stage}: the file's other certificates had other settings: cleared")
        rec["runs"] = ((old.get("runs") or []) if same else []) + [run_rec]
        if same and "eigenvalues" in rec:
            rec["eigenvalues"] = {**(old.get("eigenvalues") or {}), **rec["eigenvalues"]}
        if same and old.get("mujoco_check"):
            rec["mujoco_check"] = old["mujoco_check"]  # until this run computes its own
        cmeta[stage] = rec

    def save():
        cmeta.update(date=time.strftime("%Y-%m-%dT%H:%M:%S%z"), code_version=code_version(), command=command,
                     wall_seconds=time.perf_counter() - t0)
        meta["certificates"] = cmeta
        new = {k: v for k, v in arrays.items()}
        new.update(cert)
        new["meta"] = np.array(json.dumps(meta, default=float))
        atomic_savez(dest, new)

    if not cells:
        say(f"nothing to certify: every solved gait has the {', '.join(asked)} certificates")
        summary.update(out=str(library), certificates={k: v for k, v in cmeta.items() if k != "code_version"},
                       wall_seconds=time.perf_counter() - t0)
        return summary
    runner = None
    if "nlp" in only:
        from ..model import assets

        m = assets.load_model("flat")
        put("cert_id_residual_coef", [coefficient_residual(m, arrays, i, j) for i, j in cells])
        status = _status_strings(meta, vx, vy)
        put("cert_nlp_status", [status.get((i, j), "") for i, j in cells], dtype=str)
        cls = np.broadcast_to((np.abs(vy) < 1e-9)[None, :], shape)
        sm = smoothness({k: arrays[k] for k in ("alpha", "ddq", "p_xy", "v_xy", "u", "lam")}, solved,
                        arrays.get("stat_objective"), cls)
        cert["cert_smooth_deviation"] = sm["deviation"]
        cert["cert_smooth_objective_deviation"] = sm["objective_deviation"]
        cmeta["nlp"] = {"smoothness_threshold": sm["threshold"],
                        "smoothness_outliers": [[float(vx[i]), float(vy[j])] for i, j in sm["outliers"]]}
        say(f"nlp: {len(cells)} gaits, smoothness outliers {cmeta['nlp']['smoothness_outliers']}")
    if "closed_loop" in only:
        runner = Runner(str(library), engine, chunk, preset=preset, params_file=params_file)
        commands = np.array([(vx[i], vy[j]) for i, j in cells])
        starts = [_start(arrays, i, j, runner.m.nq) for i, j in cells]
        t1 = time.perf_counter()
        cl = closed_loop(runner, cells, commands, starts, seconds)
        rec = {"seconds": seconds, "engine": engine, "rollouts": len(cells), "controller": runner.controller,
               "velocity_tolerance": VELOCITY_TOLERANCE, "wall_seconds": time.perf_counter() - t1,
               **dict(runner.timing), "walked": int(cl["walks"].sum()), "survived": int(cl["survived"].sum()),
               "count": len(cells), "worst_velocity_error": _nanmax(cl["velocity_error"])}
        summary["orbit_run"] = dict(rec)
        if keep_closed_loop:
            adopt("closed_loop", rec)
            put("cert_survived", cl["survived"].astype(float))
            put("cert_velocity_error", cl["velocity_error"])
            put("cert_output_rms", cl["out_rmse"])
            put("cert_tau_peak", cl["tau_peak"])
            rec.update(_closed_loop_counts(cert))
        say(f"closed loop: {int(cl['walks'].sum())}/{len(cells)} walk {seconds:g} s within "
            f"{VELOCITY_TOLERANCE} m/s (worst {_nanmax(cl['velocity_error'])}, {rec['wall_seconds']:.0f} s, "
            f"compile {runner.timing['compile_seconds']:.0f} s)")
        save()
    if "stability" in only or "decay" in only:
        ok = [k for k in range(len(cells)) if cl["survived"][k] and (cl["cap_k"][k] >= 0).all()]
        fell = [cells[k] for k in range(len(cells)) if k not in ok]
    if "stability" in only:
        rec = {"controller": runner.controller, "orbit_seconds": seconds,
               "map": "stride (left step then right step), each step's Jacobian by central differences",
               "section": f"{SECTION_STEPS} control steps after the controller's impact",
               "coordinates": "36 reduced (hzd_jax.lab.poincare)" if dims is None else f"first {dims} of 36 (sub-block)",
               "eps": eps, "validity": {"leak_max": LEAK_MAX, "restart_max": RESTART_MAX,
                                        "fixed_point_max": FIXED_POINT_MAX},
               "eigenvalues": {}}
        adopt("stability", rec)
        put("cert_stability_valid", [0.0] * len(fell), at=fell)  # no orbit: not trusted
        for name in ("cert_spectral_radius", "cert_spectral_radius_fixed_timing", "cert_spectral_radius_plain",
                     "cert_fixed_point_residual", "cert_poincare_leak", "cert_restart_residual"):
            put(name, [np.nan] * len(fell), at=fell)
        rec.update(_stability_counts(cert, shape, vx, vy))
        per_batch = max(1, chunk // (2 * _rows(1 + 2 * 36, True)))  # gaits whose one-step rollouts fill a chunk
        width = min(chunk, 2 * _rows(1 + 2 * 36, True) * per_batch) if len(ok) > per_batch else None
        t1, c0, st_all = time.perf_counter(), runner.timing["compile_seconds"], []
        for b in range(0, len(ok), per_batch):
            ks = ok[b:b + per_batch]
            at = [cells[k] for k in ks]
            st = stability(runner, [(sections_of(cl)[k], commands[k]) for k in ks], eps, dims, width)
            st_all += st
            put("cert_spectral_radius", [s["spectral_radius"] if s["valid"] else np.nan for s in st], at=at)
            put("cert_stability_valid", [float(trusted(s)) for s in st], at=at)
            for name, key in (("cert_fixed_point_residual", "fixed_point_residual"), ("cert_poincare_leak", "leak"),
                              ("cert_restart_residual", "restart_residual"),
                              ("cert_spectral_radius_fixed_timing", "spectral_radius_fixed_timing"),
                              ("cert_spectral_radius_plain", "spectral_radius_plain")):
                put(name, [s[key] for s in st], at=at)
            rec["eigenvalues"].update({f"{vx[i]:+.2f},{vy[j]:+.2f}": s["eigenvalues"] for (i, j), s in zip(at, st)})
            run_rec.update(stability_rollouts=int(sum(s["rollouts"] for s in st_all)),
                           stability_seconds=time.perf_counter() - t1,
                           stability_compile_seconds=runner.timing["compile_seconds"] - c0)
            rec.update(_stability_counts(cert, shape, vx, vy))
            save()
            say(f"stability: {b + len(ks)}/{len(ok)} orbits, {rec['stable']}/{rec['count']} of the file's with "
                f"spectral radius < 1 (max {rec['max_spectral_radius']}), {time.perf_counter() - t1:.0f} s")
        if st_all:
            rec["guard_events"] = float(np.mean([s["guard_events"] for s in st_all]))
            rec["max_aligned_restart_residual"] = _nanmax([s["forced_restart_residual"] for s in st_all])
        if check_mujoco:
            rec["mujoco_check"] = mujoco_check(runner, cells, commands, starts, seconds, ok, st_all,
                                               check_mujoco, eps, dims, vx, vy)
            say(f"MuJoCo C check: {rec['mujoco_check']}")
    if "decay" in only:
        rec = {"controller": runner.controller, "orbit_seconds": seconds,
               "section": f"{SECTION_STEPS} control steps after the controller's impact (left stance)",
               "scale": DECAY_SCALE, "directions": DECAY_DIRS, "strides": DECAY_STRIDES, "seed": DECAY_SEED}
        adopt("decay", rec)
        put("cert_decay_valid", [0.0] * len(fell), at=fell)
        put("cert_decay_rate", [np.nan] * len(fell), at=fell)
        rd = Runner(str(library), engine, chunk, n_caps=2 * DECAY_STRIDES + 1, preset=preset, params_file=params_file)
        t1 = time.perf_counter()
        res = decay_rates(rd, [(sections_of(cl)[k][0], commands[k]) for k in ok]) if ok else []
        at = [cells[k] for k in ok]
        put("cert_decay_rate", [r["rate"] for r in res], at=at)
        put("cert_decay_valid", [float(r["ok"]) for r in res], at=at)
        run_rec.update(decay_rollouts=len(ok) * (DECAY_DIRS + 1), decay_seconds=time.perf_counter() - t1,
                       decay_compile_seconds=rd.timing["compile_seconds"])
        rec.update(_decay_counts(cert, shape, vx, vy))
        save()
        say(f"decay: {rec['decaying']}/{rec['count']} of the file's with decay rate < 1 (max {rec['max_decay_rate']}), "
            f"{time.perf_counter() - t1:.0f} s")
    if off_grid:
        runner = runner or Runner(str(library), engine, chunk, preset=preset, params_file=params_file)
        cmeta["off_grid"] = {**off_grid_check(runner, arrays, off_grid, seconds, off_grid_seed),
                             "controller": runner.controller}
        say(f"off grid: {cmeta['off_grid']['walked']}/{off_grid} walk within {VELOCITY_TOLERANCE} m/s")
    save()
    summary.update(out=str(dest), certificates={k: v for k, v in cmeta.items() if k != "code_version"},
                   wall_seconds=time.perf_counter() - t0)
    return summary


def _done(cert: dict, stage: str, shape) -> np.ndarray:
    """(n_vx, n_vy) bool: the gaits whose `stage` certificate the file holds (DONE_ARRAY finite)."""
    a = cert.get(DONE_ARRAY[stage])
    return np.zeros(shape, bool) if a is None or a.shape != shape else np.isfinite(np.asarray(a, float))


def _closed_loop_counts(cert: dict) -> dict:
    """The closed-loop record's counts over every gait of the file that has the certificate."""
    sv, ve = np.asarray(cert["cert_survived"], float), np.asarray(cert["cert_velocity_error"], float)
    done = np.isfinite(sv)
    walks = (sv > 0) & (np.nan_to_num(ve, nan=np.inf) <= VELOCITY_TOLERANCE)
    return {"count": int(done.sum()), "survived": int((sv[done] > 0).sum()), "walked": int(walks[done].sum()),
            "worst_velocity_error": _nanmax(np.where(done, ve, np.nan))}


def _over_file(cert: dict, value: str, valid: str, shape, vx, vy) -> tuple:
    """(done, values, valid) over every gait of the file that has a stage's certificate (`valid` finite), the
    values NaN elsewhere, and the [vx, vy] of the largest value (None without one)."""
    done, r, v = certified(cert[value], cert[valid])
    worst = None
    if np.isfinite(r).any():
        i, j = np.unravel_index(int(np.nanargmax(r)), shape)
        worst = [float(vx[i]), float(vy[j])]
    return done, r, v, worst


def _stability_counts(cert: dict, shape, vx, vy) -> dict:
    """The stability record's counts over every gait of the file that has the certificate."""
    done, r, valid, worst = _over_file(cert, "cert_spectral_radius", "cert_stability_valid", shape, vx, vy)
    return {"count": int(done.sum()), "stable": int(np.sum(r < 1)), "max_spectral_radius": _nanmax(r),
            "valid": int(np.sum(valid == 1)), "stable_valid": int(np.sum((r < 1) & (valid == 1))), "worst": worst}


def _decay_counts(cert: dict, shape, vx, vy) -> dict:
    """The decay record's counts over every gait of the file that has the certificate."""
    done, r, valid, worst = _over_file(cert, "cert_decay_rate", "cert_decay_valid", shape, vx, vy)
    return {"count": int(done.sum()), "valid": int(np.sum(valid == 1)), "decaying": int(np.sum(r < 1)),
            "max_decay_rate": _nanmax(r), "worst": worst}


def _nanmax(a):
    a = np.asarray(a, float)
    return float(np.nanmax(a)) if np.isfinite(a).any() else None


def _start(arrays, i, j, nq):
    x0 = np.asarray(arrays["x0"][i, j, 0], float)
    q = x0[:nq].copy()
    q[3:7] /= np.linalg.norm(q[3:7])
    return q, x0[nq:].copy()


def _status_strings(meta, vx, vy) -> dict:
    """(i, j) -> the solver status of the attempt that produced each gait (from the build's record in meta)."""
    out = {}
    for g in ((meta.get("build") or {}).get("gaits") or []):
        i = int(np.argmin(np.abs(vx - g["vx"])))
        j = int(np.argmin(np.abs(vy - g["vy"])))
        att = [a for a in g.get("attempts", []) if a.get("success")]
        att = [a for a in att if a.get("replaced")] or att
        if att:
            out[(i, j)] = str(att[-1].get("status") or "")
    return out


def off_grid_check(runner: Runner, arrays, n: int, seconds: float, seed: int = 0) -> dict:
    """n commands uniform in the grid's box (seeded), each walked from the nearest gait's initial state,
    one batched run: counts and the worst velocity error."""
    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    rng = np.random.default_rng(seed)
    cmds = np.stack([rng.uniform(vx[0], vx[-1], n), rng.uniform(vy[0], vy[-1], n)], 1)
    starts = [runner.spec.initial_state(c) for c in cmds]
    t1 = time.perf_counter()
    cols, ex = runner.run(seconds, starts, [runner.params(c) for c in cmds], cmds)
    verr = np.where(cols["survived"] & (ex["n_judged"] > 0), ex["verr_max"], np.nan)
    walks = cols["survived"] & (np.nan_to_num(verr, nan=np.inf) <= VELOCITY_TOLERANCE)
    worst = [cmds[k].tolist() for k in np.nonzero(~walks)[0][:20]]
    return {"commands": int(n), "seed": seed, "seconds": seconds, "survived": int(cols["survived"].sum()),
            "walked": int(walks.sum()), "fraction": float(walks.mean()), "worst_velocity_error": _nanmax(verr),
            "failed_commands": worst, "wall_seconds": time.perf_counter() - t1}


def mujoco_check(runner: Runner, cells, commands, starts, seconds, ok, st, k: int, eps, dims, vx, vy) -> list[dict]:
    """The spectral radius of k of the certified gaits recomputed with MuJoCo C (closed loop for the
    section states, then the perturbed one-step rollouts) on the MJX runner's library and controller, against
    the MJX value."""
    r = Runner(runner.library, "mujoco", preset=runner.preset, params_file=runner.params_file)
    pick = [ok[p] for p in np.unique(np.round(np.linspace(0, len(ok) - 1, k)).astype(int))] if ok else []
    out = []
    for g in pick:
        cl = closed_loop(r, [cells[g]], commands[g:g + 1], [starts[g]], seconds)
        if not (cl["survived"][0] and (cl["cap_k"][0] >= 0).all()):
            out.append({"vx": float(vx[cells[g][0]]), "vy": float(vy[cells[g][1]]), "mujoco": None})
            continue
        s = stability(r, [(sections_of(cl)[0], commands[g])], eps, dims)[0]
        out.append({"vx": float(vx[cells[g][0]]), "vy": float(vy[cells[g][1]]), "mujoco": s["spectral_radius"],
                    "mjx": st[ok.index(g)]["spectral_radius"]})
    return out


__all__ = ["certify", "SectionController", "SectionParams", "Runner", "closed_loop", "stability", "sections_of",
           "coefficient_residual", "off_grid_check", "trusted", "mujoco_check", "capture_index", "perturbation_decay", "decay_rates", "CertifyError",
           "VELOCITY_TOLERANCE", "STAGES", "DONE_ARRAY"]
