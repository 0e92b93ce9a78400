"""Summary of a library file: grid, converged count, failed gaits, and the distribution of the
solver's per-gait iterations, seconds and objective (the `hzd gaits info` and build summary).
No JAX: reads the file with NumPy only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .record import CERT_ARRAYS, COEF_FIELDS, load_library_arrays


def distribution(values) -> dict:
    """{n, min, median, mean, p90, max} of the finite values (None entries when there are none)."""
    v = np.asarray([x for x in np.ravel(values) if x is not None], float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "min": None, "median": None, "mean": None, "p90": None, "max": None}
    return {"n": int(v.size), "min": float(v.min()), "median": float(np.median(v)), "mean": float(v.mean()),
            "p90": float(np.percentile(v, 90)), "max": float(v.max())}


def certified(values, valid, solved=None) -> tuple:
    """(done, values, valid) of a stage's certificate arrays: done where `valid` is finite (and the gait solved,
    given `solved`), the values NaN elsewhere."""
    r, v = np.asarray(values, float), np.asarray(valid, float)
    done = np.isfinite(v) if solved is None else np.asarray(solved, bool) & np.isfinite(v)
    return done, np.where(done, r, np.nan), v


def library_file_summary(path: str | Path, model_hash: str | None = None) -> dict:
    """Summary dict of a library file (keys: library, vx, vy, count, solved, failed, iterations,
    seconds, objective, max_constraint_violation, attempts, model_hash, code_version, cost_weights,
    built_by (command, wall time of the run that wrote it and of all the build's runs), ...)."""
    arrays, meta = load_library_arrays(path, model_hash)
    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    solved = np.asarray(arrays["solved"], bool)
    failed = [[float(vx[i]), float(vy[j])] for i, j in zip(*np.nonzero(~solved))]
    s = {"library": str(path), "vx": vx.tolist(), "vy": vy.tolist(), "count": int(solved.size),
         "solved": int(solved.sum()), "failed": failed, "format_version": meta.get("format_version"),
         "degree": meta.get("degree"), "step_time": meta.get("step_time"), "model_hash": meta.get("model_hash"),
         "code_version": meta.get("code_version"), "cost_weights": meta.get("cost_weights"),
         "solver": meta.get("solver")}
    for k in ("iterations", "seconds", "objective", "max_constraint_violation"):
        a = arrays.get(f"stat_{k}")
        s[k] = distribution(a[solved]) if a is not None else distribution([])
    gaits = (meta.get("build") or {}).get("gaits") or []
    s["attempts"] = distribution([len(g.get("attempts", [])) for g in gaits])
    s["retried"] = [[g["vx"], g["vy"]] for g in gaits if len(g.get("attempts", [])) > 1]
    b = meta.get("build") or {}
    run = b.get("run") or {}
    s["built_by"] = {"command": run.get("command"), "wall_seconds": run.get("wall_seconds"),
                     "wall_seconds_all_runs": b.get("wall_seconds_all_runs"), "runs": b.get("runs"),
                     "date": b.get("date")}
    s["smoothness"], s["certificates"], s["gaits"] = certificate_summary(arrays, meta)
    return s


#: Certificate rows of the `hzd gaits info` table: (array, label, format).
CERT_ROWS = (("stat_dynamics_residual_mujoco", "id_residual_nodes", ".1e"), ("cert_id_residual_coef", "id_residual_coef", ".1e"),
             ("cert_smooth_deviation", "smooth_deviation", ".2f"), ("cert_velocity_error", "velocity_error [m/s]", ".3f"),
             ("cert_output_rms", "output_rms", ".4f"), ("cert_tau_peak", "tau_peak [N m]", ".0f"),
             ("cert_spectral_radius", "spectral_radius", ".3f"),
             ("cert_spectral_radius_fixed_timing", "spectral_radius_fixed_timing", ".3f"),
             ("cert_spectral_radius_plain", "spectral_radius_plain", ".3f"), ("cert_decay_rate", "decay_rate", ".3f"))


def certificate_summary(arrays: dict, meta: dict) -> tuple[dict, dict, list]:
    """(smoothness {threshold, outliers, deviation distribution} computed from the coefficients,
    certificates {array: distribution over the solved gaits, walked, stable, stored settings}, per-gait
    rows [{vx, vy, solved, objective, max_constraint_violation, <certificate>...}])."""
    from .smoothness import smoothness

    vx, vy = np.asarray(arrays["vx_axis"], float), np.asarray(arrays["vy_axis"], float)
    solved = np.asarray(arrays["solved"], bool)
    cls = np.broadcast_to((np.abs(vy) < 1e-9)[None, :], solved.shape)
    sm = smoothness({k: arrays[k] for k in COEF_FIELDS}, solved, arrays.get("stat_objective"), cls)
    smooth = {"threshold": sm["threshold"], "deviation": distribution(sm["deviation"][solved]),
              "outliers": [[float(vx[i]), float(vy[j]), float(sm["deviation"][i, j]), str(sm["worst_field"][i, j])]
                           for i, j in sm["outliers"]]}
    cm = dict(meta.get("certificates") or {})
    cert = {k: distribution(np.asarray(arrays[k], float)[solved]) for k, _, _ in CERT_ROWS
            if k in arrays and arrays[k].dtype.kind == "f"}
    if "cert_survived" in arrays:
        sv, ve = np.asarray(arrays["cert_survived"], float), np.asarray(arrays["cert_velocity_error"], float)
        done = solved & np.isfinite(sv)
        tol = (cm.get("closed_loop") or {}).get("velocity_tolerance", 0.05)
        cert["closed_loop"] = {"checked": int(done.sum()), "survived": int((sv[done] > 0).sum()),
                               "walked": int(((sv > 0) & (np.nan_to_num(ve, nan=np.inf) <= tol))[done].sum()),
                               "velocity_tolerance": tol, "seconds": (cm.get("closed_loop") or {}).get("seconds"),
                               "controller": _controller_label((cm.get("closed_loop") or {}).get("controller"))}
    if "cert_spectral_radius" in arrays:
        rho = np.asarray(arrays["cert_spectral_radius"], float)
        done = solved & np.isfinite(rho)
        va = np.asarray(arrays["cert_stability_valid"], float) if "cert_stability_valid" in arrays else None
        sm_meta = cm.get("stability") or {}
        cert["stability"] = {"checked": int(done.sum()), "stable": int((rho[done] < 1).sum()),
                             "max_spectral_radius": float(rho[done].max()) if done.any() else None,
                             "valid": None if va is None else int((va[done] == 1).sum()),
                             "stable_valid": None if va is None else int(((rho < 1) & (va == 1))[done].sum()),
                             "mujoco_check": sm_meta.get("mujoco_check"),
                             "controller": _controller_label(sm_meta.get("controller"))}
        if va is not None:  # over the trusted linearizations, with and without the timing term
            ok = done & (va == 1)
            fixed = np.asarray(arrays.get("cert_spectral_radius_fixed_timing", np.full(rho.shape, np.nan)), float)
            cert["stability"].update(
                max_valid=float(rho[ok].max()) if ok.any() else None,
                stable_valid_fixed_timing=int((fixed[ok] < 1).sum()),
                max_valid_fixed_timing=float(np.nanmax(fixed[ok])) if np.isfinite(fixed[ok]).any() else None)
    if "cert_decay_rate" in arrays:
        done, rate, valid = certified(arrays["cert_decay_rate"], arrays["cert_decay_valid"], solved)
        cert["decay"] = {"checked": int(done.sum()), "decaying": int(np.sum(rate < 1)),
                         "valid": int((valid[done] == 1).sum()),
                         "max_decay_rate": float(np.nanmax(rate)) if np.isfinite(rate).any() else None,
                         "controller": _controller_label((cm.get("decay") or {}).get("controller"))}
    if cm.get("off_grid"):
        cert["off_grid"] = {k: cm["off_grid"].get(k) for k in ("commands", "seconds", "walked", "fraction",
                                                               "worst_velocity_error")}
        cert["off_grid"]["controller"] = _controller_label(cm["off_grid"].get("controller"))
    if cm:
        cert["certified"] = {"date": cm.get("date"), "command": cm.get("command")}
    rows = []
    for i in range(len(vx)):
        for j in range(len(vy)):
            r = {"vx": float(vx[i]), "vy": float(vy[j]), "solved": bool(solved[i, j])}
            for k in ("objective", "max_constraint_violation", "dynamics_residual_mujoco"):
                a = arrays.get(f"stat_{k}")
                if a is not None:
                    r[k] = _num(a[i, j])
            r["smooth_deviation"] = _num(sm["deviation"][i, j])
            r["smooth_objective_deviation"] = _num(sm["objective_deviation"][i, j])
            for k in CERT_ARRAYS:
                if k in arrays and k not in ("cert_smooth_deviation", "cert_smooth_objective_deviation"):
                    v = arrays[k][i, j]
                    r[k[5:]] = str(v) if arrays[k].dtype.kind == "U" else _num(v)
            rows.append(r)
    return smooth, cert, rows


def _controller_label(c) -> str:
    """'preset NAME' (+ ' + FILE') of a certificate's controller record; 'preset paper' for files certified before
    the controller was recorded (the only controller certify used then)."""
    c = c or {}
    return f"preset {c.get('preset') or 'paper'}" + (f" + {c['params_file']}" if c.get("params_file") else "")


def _num(v):
    v = float(v)
    return v if np.isfinite(v) else None


def format_summary(s: dict) -> str:
    """The summary table printed by `hzd gaits build` and `hzd gaits info`."""
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    vx, vy = s["vx"], s["vy"]
    lines = [f"gait library {s['library']}",
             f"  grid: vx {vx[0]:+.2f}..{vx[-1]:+.2f} ({len(vx)}) x vy {vy[0]:+.2f}..{vy[-1]:+.2f} ({len(vy)})",
             f"  converged: {s['solved']}/{s['count']}" + (f"; failed: {s['failed']}" if s["failed"] else ""),
             f"  {'':<26}{'min':>11}{'median':>11}{'mean':>11}{'p90':>11}{'max':>11}"]
    for k, fmt in (("iterations", ".0f"), ("seconds", ".2f"), ("objective", ".4g"),
                   ("max_constraint_violation", ".2e"), ("attempts", ".0f")):
        d = s.get(k) or {}
        lines.append(f"  {k:<26}" + "".join(f"{f(d.get(q), fmt):>11}" for q in ("min", "median", "mean", "p90", "max")))
    cert = s.get("certificates") or {}
    for k, label, fmt in CERT_ROWS:
        d = cert.get(k)
        if d and d.get("n"):
            lines.append(f"  {label:<26}" + "".join(f"{f(d.get(q), fmt):>11}" for q in ("min", "median", "mean", "p90", "max")))
    sm = s.get("smoothness")
    if sm is not None:
        lines.append(f"  smoothness: {len(sm['outliers'])} outlier(s) above {sm['threshold']:g} neighbour steps"
                     + (": " + ", ".join(f"({a:+.2f}, {b:+.2f}) {d:.1f} [{w}]" for a, b, d, w in sm["outliers"][:8])
                        if sm["outliers"] else ""))
    if cert.get("closed_loop"):
        c = cert["closed_loop"]
        lines.append(f"  closed loop ({f(c.get('seconds'), 'g')} s, {c.get('controller')}): walked {c['walked']}/"
                     f"{c['checked']} within {c['velocity_tolerance']} m/s, survived {c['survived']}/{c['checked']}")
    if cert.get("stability"):
        c = cert["stability"]
        lines.append(f"  stability ({c.get('controller')}): spectral radius < 1 for {c['stable']}/{c['checked']}, max "
                     f"{f(c.get('max_spectral_radius'), '.3f')}"
                     + ("" if c.get("valid") is None else
                        f"; linearization trusted for {c['valid']}/{c['checked']}: < 1 for {c['stable_valid']} of them "
                        f"(max {f(c.get('max_valid'), '.3f')}), without the timing term {c['stable_valid_fixed_timing']} "
                        f"(max {f(c.get('max_valid_fixed_timing'), '.3f')})"))
    if cert.get("decay"):
        c = cert["decay"]
        lines.append(f"  decay oracle ({c.get('controller')}): perturbations decay (rate < 1 per stride) on "
                     f"{c['decaying']}/{c['checked']} ({c['valid']} followed to the end), max rate {f(c.get('max_decay_rate'), '.3f')}")
    if cert.get("off_grid"):
        c = cert["off_grid"]
        lines.append(f"  off grid ({c.get('controller')}): {c['walked']}/{c['commands']} random commands walk "
                     f"{f(c.get('seconds'), 'g')} s within the tolerance ({100 * (c.get('fraction') or 0):.1f} %)")
    bb, cv = s.get("built_by") or {}, s.get("code_version") or {}
    if bb.get("command") or bb.get("wall_seconds") is not None:
        lines.append(f"  built by: {bb.get('command') or '-'} ({f(bb.get('wall_seconds'), '.0f')} s; "
                     f"{f(bb.get('wall_seconds_all_runs'), '.0f')} s over {bb.get('runs')} run(s)), code "
                     f"{cv.get('git_describe') or cv.get('package')}")
    if s.get("wall_seconds") is not None:
        lines.append(f"  wall time this run: {s['wall_seconds']:.1f} s with {s.get('workers')} worker(s) "
                     f"({s.get('executor')}); solved this run {s.get('solved_this_run')}, "
                     f"before {s.get('solved_before')}, attempts {s.get('attempts_this_run')}")
    return "\n".join(lines)
