"""Why the swing foot pitch lags: its output acceleration split by joint, from an `hzd walk --out` record.

    python -m experiments.walk_foot_diag RUN.npz [--t0 3] [--library gaits/cassie_library.npz]

For every recorded control step (state x_k, the motor command u_k applied over the next period) this
replays the state in MuJoCo C (mj_forward) three times: with u_k (the plant's qacc), with the feedforward
alone (clip(u_ff)), and with the planned torque u*(tau) of the gait. It also evaluates the feedforward's
target qdd^d (the library's qdd*(tau) at v_bar_{k-1}; base x, y unregulated here, they do not enter the
foot's pitch). The swing foot's absolute pitch is y_8 = sole pitch, so

    yddot_8 = J_8(q) qacc + Jdot_8 qdot,

and J_8,j (qacc_j - qdd^d_j) is joint j's share of the output acceleration the feedforward did not plan.
Printed per phase bin (mean over the steps after t0): the output error y_8, its rate, its acceleration
(yddot) and the residual of the account below, the acceleration shares of the pitch chain (pelvis,
swing hip pitch, knee, shin spring, tarsus, heel spring, foot), the PD's share J_8 (qacc(u) - qacc(u_ff))
and that of the foot pitch's own PD term alone (pd_own), the swing foot's torques u_ff, u, u* [N m,
motor side], and t_*: the swing foot joint torque [N m] that each output's PD term K_p,i y_i + K_d,i dy_i
puts on the swing foot motor through -(dy/dq_m)^-1 (eq. 21; stance foot passive, the default). The run's
gains are given by --kp / --kd, its eq. 21 form by --pd-coupling (default: the controller's).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

CHAIN = ("hip_pitch", "knee", "shin", "tarsus", "heel_spring", "foot")
#: column names of the nine outputs (spec.OUTPUT_NAMES order)
SHORT = ("p_roll", "p_pitch", "st_yaw", "st_len", "sw_len", "sw_pitch", "sw_roll", "sw_yaw", "sw_foot")


def main(argv=None):
    import jax
    import jax.numpy as jnp
    import mujoco

    from hzd_jax.commands.walk import parse_gains
    from hzd_jax.control.controller import PAPER_KD, PAPER_KP, PD_COUPLING, WalkingController
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.model import assets, spec

    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--t0", type=float, default=3.0)
    ap.add_argument("--library", default="gaits/cassie_library.npz")
    ap.add_argument("--bins", type=int, default=10)
    ap.add_argument("--kp", default=None, help="the run's K_p, 9 comma-separated numbers (default the paper's)")
    ap.add_argument("--kd", default=None)
    ap.add_argument("--pd-coupling", type=float, default=PD_COUPLING,
                    help="the run's Params.pd_coupling (eq. 21's Jacobian; default the controller's)")
    ap.add_argument("--json", dest="json_out", default=None, help="write the table as JSON here")
    a = ap.parse_args(argv)

    with np.load(a.run, allow_pickle=False) as f:
        z = {k: f[k] for k in f.files}
    m = assets.load_model("flat")
    d = mujoco.MjData(m)
    lib, _ = load_gaits(a.library, assets.file_hash(), dtype=jnp.float32)
    nm = NominalModel.from_mjmodel(m)
    kin_fn = jax.jit(lambda q, st: nm.kinematics(q, st))
    ctl = WalkingController(nm, lib.step_time)

    @jax.jit
    def pd_map(q, st):
        """(10, 9) joint-side torque per unit output PD term e_i (the controller's eq. 21; stance foot passive,
        the default)."""
        kin = nm.kinematics(q, st)
        return jax.vmap(lambda e: ctl.pd_torque(kin, st, 0.0, e, a.pd_coupling), out_axes=1)(jnp.eye(9, dtype=q.dtype))

    @jax.jit
    def plan(v_last, st, tau):
        g, _ = lib.interpolate(v_last[0], v_last[1])
        return g.curve("ddq", st, tau)[0], g.curve("u", st, tau)[0]

    t, qpos, qvel, ctrl = z["t"], z["qpos"], z["qvel"], z["ctrl"]
    alive = z["alive"].astype(bool)
    n = len(t) if alive.all() else int(np.argmin(alive))
    lim = m.actuator_ctrlrange[:, 1]
    gear = m.actuator_gear[:, 0]
    kp = parse_gains(a.kp, "--kp") if a.kp else np.asarray(PAPER_KP)
    kd = parse_gains(a.kd, "--kd") if a.kd else np.asarray(PAPER_KD)
    rows = []
    for k in range(1, n):  # row k's ctrl was computed from the state after row k-1's physics
        if t[k] < a.t0:
            continue
        st = bool(z["info.stance_right"][k])
        sw = "left" if st else "right"
        tau = float(z["info.tau"][k])
        q, v = qpos[k - 1], qvel[k - 1]
        kin = kin_fn(jnp.asarray(q, jnp.float32), st)
        J8 = np.asarray(kin.Jy[8], float)
        qdd, u_plan = (np.asarray(x, float) for x in plan(jnp.asarray(z["info.v_last"][k]), st, jnp.float32(min(tau, 1.0))))
        acc = {}
        e = kp * z["info.y"][k] + kd * z["info.dy"][k]  # the PD terms K_p y + K_d dy of eq. 21
        M = np.asarray(pd_map(jnp.asarray(q, jnp.float32), st), float)
        foot = spec.ACTUATOR_NAMES.index(f"{sw}_foot")
        tau_foot = M[foot] * e  # swing foot joint torque [N m] from each output's PD term
        u_own = z["info.u_ff"][k] + M[:, 8] * e[8] / gear
        for name, u in (("u", ctrl[k]), ("ff", np.clip(z["info.u_ff"][k], -lim, lim)), ("plan", np.clip(u_plan, -lim, lim)),
                        ("own", np.clip(u_own, -lim, lim))):
            d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
            mujoco.mj_forward(m, d)
            acc[name] = d.qacc.copy()
        share = {"pelvis": float(J8[3:6] @ (acc["ff"][3:6] - qdd[3:6]))}
        for j in CHAIN:
            i = spec.qvel_index(sw, j)
            share[j] = float(J8[i] * (acc["ff"][i] - qdd[i]))
        share["other"] = float(J8 @ (acc["ff"] - qdd)) - sum(share.values())
        yd8 = J8 @ v  # actual output rate; its difference over rows is yddot (below)
        rows.append(dict(tau=tau, y=float(z["info.y"][k, 8]), dy=float(z["info.dy"][k, 8]), yd8=float(yd8),
                         yddot=0.0, resid=0.0,
                         pd=float(J8 @ (acc["u"] - acc["ff"])), pd_own=float(J8 @ (acc["own"] - acc["ff"])), plan_vs_ff=float(J8 @ (acc["plan"] - acc["ff"])),
                         u_ff=float(z["info.u_ff"][k, foot]), u=float(z["info.u"][k, foot]),
                         u_plan=float(u_plan[foot]), **{f"s_{k2}": v2 for k2, v2 in share.items()},
                         **{f"t_{SHORT[i]}": float(tau_foot[i]) for i in range(9)}))
    keys = list(rows[0])
    arr = np.array([[r[k2] for k2 in keys] for r in rows])
    # yddot_8 by central differences of the actual rate (rows inside one step only); resid closes the account,
    # yddot - ydd^d - pd - sum(s_*) = J_8 qdd^d + Jdot_8 qdot - ydd^d: how far the plan's qdd* at the current
    # state is from the desired output acceleration
    dtc = float(t[1] - t[0])
    col = {k2: j for j, k2 in enumerate(keys)}
    yd_rate = arr[:, col["yd8"]]
    ydd = np.zeros(len(arr))
    ydd[1:-1] = (yd_rate[2:] - yd_rate[:-2]) / (2 * dtc)
    same = np.zeros(len(arr), bool)
    same[1:-1] = (np.diff(arr[:, 0])[1:] > 0) & (np.diff(arr[:, 0])[:-1] > 0)
    yd_des = yd_rate - arr[:, col["dy"]]  # desired rate dy^d/dt
    ydd_des = np.zeros(len(arr))
    ydd_des[1:-1] = (yd_des[2:] - yd_des[:-2]) / (2 * dtc)
    shares = arr[:, [col[c] for c in keys if c.startswith("s_")]].sum(1)
    arr[:, col["yddot"]] = ydd
    arr[:, col["resid"]] = ydd - ydd_des - arr[:, col["pd"]] - shares
    arr = arr[same]
    edges = np.linspace(0.0, 1.0, a.bins + 1)
    b = np.clip(np.digitize(arr[:, 0], edges) - 1, 0, a.bins - 1)
    table = []
    for i in range(a.bins):
        sel = b == i
        if sel.any():
            table.append({"tau": f"{edges[i]:.1f}-{edges[i + 1]:.1f}", "n": int(sel.sum()),
                          **{k2: float(arr[sel, j].mean()) for j, k2 in enumerate(keys) if k2 != "tau"}})
    cols = [k2 for k2 in keys if k2 not in ("tau", "yd8")]
    print("tau      n    " + " ".join(f"{c[:9]:>9}" for c in cols))
    for r in table:
        print(f"{r['tau']:8} {r['n']:4d} " + " ".join(f"{r[c]:+9.3f}" for c in cols))
    print("(y [rad], dy [rad/s]; pd, plan_vs_ff and s_* [rad/s^2]: shares of the foot pitch's acceleration; "
          "u_ff, u, u_plan: swing foot motor [N m]; t_*: swing foot joint torque from each output's PD term [N m])")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump({"run": a.run, "t0": a.t0, "bins": table}, f, indent=1)
    return table


if __name__ == "__main__":
    main()
