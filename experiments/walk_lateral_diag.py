"""Per-step lateral diagnostics of a walk_probe or `hzd walk --out` recording (MuJoCo C replay of the kinematics).

    python -m experiments.walk_lateral_diag RUN.npz [--t0 3] [--t1 20]

Per step: controller's step-average velocity v_bar (stance-sole yaw frame), foot-placement offset
Delta at touch-down, step width (new stance sole relative to the old one, old sole's yaw frame),
stance-foot contact (toe/heel sphere within 1 mm of the ground: both / one / none, fraction of the
step), swing-foot pitch error y[8] just before touch-down, motor saturation (fraction of the step
with |u| > |ctrl|, per motor), clamped (v_bar outside the library grid).
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np


def main(argv=None):
    from hzd_jax.model import assets, spec

    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--t0", type=float, default=3.0)
    ap.add_argument("--t1", type=float, default=99.0)
    a = ap.parse_args(argv)
    with np.load(a.run, allow_pickle=True) as f:  # walk_probe writes info_x, hzd walk --out info.x
        z = {k.replace(".", "_"): f[k] for k in f.files}
    m = assets.load_model("flat")
    d = mujoco.MjData(m)
    t, qpos = z["t"], z["qpos"]
    alive = z["alive"].astype(bool)
    n = int(alive.sum()) if alive.all() else int(np.argmin(alive))
    gid = {k: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, k) for k in ("left_toe", "left_heel", "right_toe", "right_heel")}
    sid = {k: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, k) for k in ("left_sole", "right_sole")}
    r = m.geom_size[gid["left_toe"], 0]
    gz = np.zeros((n, 4))
    sole = np.zeros((n, 2, 3))
    sole_yaw = np.zeros((n, 2))
    for i in range(n):
        d.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        gz[i] = [d.geom_xpos[gid[k], 2] - r for k in ("left_toe", "left_heel", "right_toe", "right_heel")]
        for j, k in enumerate(("left_sole", "right_sole")):
            sole[i, j] = d.site_xpos[sid[k]]
            R = d.site_xmat[sid[k]].reshape(3, 3)
            sole_yaw[i, j] = np.arctan2(R[1, 0], R[0, 0])
    sr = z["info_stance_right"][:n].astype(int)
    imp = np.nonzero(z["info_impact"][:n])[0]
    u, ctrl = z["info_u"][:n], z["ctrl"][:n]
    sat = np.abs(u) > np.abs(ctrl) + 1e-6
    rows = []
    for a0, b0 in zip(imp[:-1], imp[1:]):
        if t[a0] < a.t0 or t[b0] > a.t1:
            continue
        st = sr[a0]  # stance leg of this step (1 = right)
        cz = gz[a0:b0, 2 * st:2 * st + 2] < 1e-3
        both, one, none = np.mean(cz.all(1)), np.mean(cz.sum(1) == 1), np.mean(~cz.any(1))
        old = sole[a0, st, :2]
        new = sole[b0, 1 - st, :2]  # the foot that touched down at b0
        psi = sole_yaw[a0, st]
        c, s = np.cos(psi), np.sin(psi)
        dp = new - old
        w = np.array([c * dp[0] + s * dp[1], -s * dp[0] + c * dp[1]])
        rows.append(dict(t=float(t[b0]), stance="R" if st else "L", v_bar=z["info_v_last"][b0].tolist(),
                         delta=z["info_delta"][b0 - 1].tolist(), step=w.tolist(), both=float(both), one=float(one),
                         none=float(none), pitch_err=float(z["info_y"][b0 - 1, 8]), tau_end=float(z["info_tau"][b0 - 1]),
                         sat={spec.ACTUATOR_NAMES[k]: round(float(sat[a0:b0, k].mean()), 2) for k in range(10) if sat[a0:b0, k].mean() > 0.02},
                         clamped=float(np.mean(z["info_clamped"][a0:b0]))))
    for rr in rows:
        print(f"{rr['t']:6.2f} {rr['stance']} vbar {rr['v_bar'][0]:+.3f} {rr['v_bar'][1]:+.3f}  delta {rr['delta'][0]:+.3f} {rr['delta'][1]:+.3f}"
              f"  step {rr['step'][0]:+.3f} {rr['step'][1]:+.3f}  both/one/none {rr['both']:.2f}/{rr['one']:.2f}/{rr['none']:.2f}"
              f"  pitch_err {rr['pitch_err']:+.3f} tau_end {rr['tau_end']:.2f} clamp {rr['clamped']:.2f} sat {rr['sat']}")
    print(json.loads(str(z["summary"]))["seconds_walked"], "s walked")
    return rows


if __name__ == "__main__":
    main()
