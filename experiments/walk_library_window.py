"""Is the gait library's interpolation part of the walking feedback? Constant commands in MuJoCo C with
the controller reading a window of the shipped library instead of all of it.

    python -m experiments.walk_library_window [--commands '[[0.5, 0.3], ...]'] [--windows 1x1,1x3y,3x1x]
        [--seconds 20] [--out FILE] [--library gaits/cassie_library.npz]

Windows around the grid gait nearest the command: `full` (the library), `1x1` (that gait only: v_bar
then selects nothing), `1x3y` (that vx, three vy: only the lateral blend), `3x1x` (three vx, that vy),
`3x3`. Defaults (paper gains) otherwise; starts from the window's gait at the command. Each run's
summary, with the step-to-step mode of each axis (hzd_jax.control.metrics.step_mode), is written
atomically after it finishes, and a rerun skips runs already in the output.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

# the XLA CPU settings of hzd walk and experiments.walk_scenarios: the same float32 rounding, so the same
# trajectories (with XLA's defaults the forward 1.0 m/s run ends at 0.192 instead of 0.051: this walking is
# that sensitive; see hzd_jax/control/README.md, seventh pass)
from hzd_jax.xla_flags import use_cpu_flags

use_cpu_flags()

WINDOWS = {"full": None, "1x1": ((0,), (0,)), "1x3y": ((0,), (-1, 0, 1)), "3x1x": ((-1, 0, 1), (0,)),
           "3x3": ((-1, 0, 1), (-1, 0, 1))}


def window(lib, x0, vx, vy, name):
    """(GaitLibrary, x0) holding the grid gaits at index offsets WINDOWS[name] around (vx, vy)."""
    import numpy as np

    from hzd_jax.gaitlib.library import GaitLibrary

    if WINDOWS[name] is None:
        return lib, x0
    ax, ay = np.asarray(lib.vx_axis), np.asarray(lib.vy_axis)
    i0, j0 = int(np.argmin(abs(ax - vx))), int(np.argmin(abs(ay - vy)))
    di, dj = WINDOWS[name]
    ii = [min(max(i0 + d, 0), len(ax) - 1) for d in di]
    jj = [min(max(j0 + d, 0), len(ay) - 1) for d in dj]
    if len(set(ii)) != len(ii) or len(set(jj)) != len(jj):
        raise ValueError(f"window {name} around ({vx}, {vy}) leaves the library grid")
    coefs = {k: v[np.ix_(ii, jj)] for k, v in lib.coefs.items()}
    return (GaitLibrary(coefs, tuple(float(ax[i]) for i in ii), tuple(float(ay[j]) for j in jj), lib.step_time,
                        lib.model_hash), np.asarray(x0)[np.ix_(ii, jj)])


def main(argv=None):
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from experiments.walk_scenarios import run_from_gait
    from hzd_jax.control.controller import Params, WalkingController
    from hzd_jax.control.gaits import load_gaits
    from hzd_jax.control.nominal import NominalModel
    from hzd_jax.control.rollout import Schedule
    from hzd_jax.model import assets

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", default="gaits/cassie_library.npz")
    ap.add_argument("--commands", default="[[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [0.0, 0.3], [0.5, 0.3]]")
    ap.add_argument("--windows", default="1x1,1x3y")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--out", default="experiments/results/walk_library_window.json")
    a = ap.parse_args(argv)
    names = a.windows.split(",")
    for n in names:
        if n not in WINDOWS:
            raise SystemExit(f"--windows: unknown window {n!r}; known: {list(WINDOWS)}")
    m = assets.load_model("flat")
    nm = NominalModel.from_mjmodel(m)
    lib_all, x0_all = load_gaits(a.library, assets.file_hash())
    ctl = WalkingController(nm, lib_all.step_time)
    f32 = jnp.float32
    step = jax.jit(ctl.step)
    out = Path(a.out)
    results = json.loads(out.read_text()) if out.exists() else {}
    for vx, vy in json.loads(a.commands):
        for n in names:
            rid = f"{vx:+.2f},{vy:+.2f}/{n}"
            if rid in results:
                continue
            lib, x0s = window(lib_all, x0_all, vx, vy, n)
            v0 = np.array([vx, vy], float)
            sched = Schedule(jnp.zeros(1, f32), jnp.asarray([v0], f32))
            # `step` compiles once per window shape (the library's grid is static)
            _, s = run_from_gait(ctl, m, lib, x0s, Params.default(nm), sched, v0, a.seconds, step)
            s.update(command=[vx, vy], window=n, window_vx=list(lib.vx_axis), window_vy=list(lib.vy_axis),
                     engine="mujoco", library=a.library)
            results[rid] = s
            results["_note"] = ("MuJoCo C, paper gains and the other defaults, constant commands, the controller "
                                "reading a window of the library (experiments.walk_library_window)")
            tmp = out.with_suffix(".json.part")
            tmp.write_text(json.dumps(results, indent=1, default=float))
            tmp.replace(out)
            sm = s["step_mode"]["y"]
            print(f"{rid}: walked {s['seconds_walked']:.2f} s, velocity error {s['velocity_error']:.3f}, "
                  f"lateral step mode |lambda| {sm['eig_abs']:.3f}", flush=True)
    return results


if __name__ == "__main__":
    main()
