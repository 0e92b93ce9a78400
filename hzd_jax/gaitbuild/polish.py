"""The polish stage of a library build: re-solve gaits that continuation left on a worse local optimum.

    hzd gaits build CONFIG      (runs it after the solves when the config has `polish:`)
    hzd gaits polish CONFIG [--tol 0.02] [--max-rounds 4] [--tries 2] [--json]   (this stage alone)

Continuation (build.py) warm-starts each gait from the solved neighbour nearest to (0, 0).
Where that neighbour's problem differs in structure, the warm start can land on another branch:
in the shipped library, four vy = 0.1 gaits warm-started from their vy = 0 neighbour (a one-domain
symmetric gait) converged to objectives 4-15 % above what their vy = 0.1 neighbours predict
(e.g. (0.5, 0.1): 1.56 against 1.33 / 1.38 at vx = 0.4 / 0.6), and their outputs differ visibly
(swing leg pitch 0.03 rad, about 2.5 cm of foot placement). The library interpolates bilinearly
between gaits, so such a gait is a seam in the controller's gait map.

An *outlier* is a solved gait whose objective exceeds, by more than `tol` (relative), the mean of
its two opposite neighbours along an axis (the lower of the two axes' predictions; only neighbours
of the same problem class count: one-domain symmetric gaits at vy = 0 have half the objective of
two-domain ones). Each outlier is re-solved warm-started from its same-class neighbours (lowest
objective first, at most `tries`, each neighbour once over all runs); the lowest-objective
successful solve replaces the gait when it improves the objective by more than `tol` / 10. A
replaced gait's mirror image (a gait with stats `mirrored_from` it) is rewritten (and, at the start,
any mirror whose source changed: hzd_jax.gaitbuild.mirror). Rounds repeat
until no gait changes (a fixed gait changes its neighbours' predictions). Every attempt is
appended to the gait's status file with `"polish": true` (so a rerun does not retry a source),
gait files are written atomically, and the library file is assembled at the end as by
`hzd gaits build`: an interrupted polish resumes by running it again (or the build command).

The same rounds also re-solve *smoothness outliers* (`smooth` > 0): gaits whose coefficients deviate
from their neighbours' interpolation by more than `smooth` typical neighbour steps
(hzd_jax.gaitlib.smoothness; the seams where continuation crossed from one problem structure to
another). Their warm starts come "from the other side": the same-class neighbours other than the one
continuation warm-started them from, the opposite neighbour first. Such a re-solve replaces the gait
when it improves the objective as above, or when it halves the gait's deviation at an objective no
more than `tol` worse.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..gaitlib.record import COEF_FIELDS, GaitRecord
from ..gaitlib.smoothness import smoothness
from .build import (Frontier, _append_attempt, _flock, _now, _open_build_dir, _write_json_atomic, assemble,
                    build_lock, gait_path, gait_stem, read_status, record_run, resolve_solver, scan, status_path)
from .config import BuildConfig, PolishConfig, polish_config
from .mirror import mirror_build_dir, write_mirror


def problem_class(rec: GaitRecord):
    """Gaits of one class have comparable objectives: symmetric one-domain (vy = 0) or two-domain."""
    ex = rec.meta.get("solver_extra", {})
    return bool(ex.get("symmetric", float(rec.vy) == 0.0))


def find_outliers(objective: dict, cls: dict, tol: float) -> list[tuple[tuple[int, int], float, float]]:
    """[(grid index, predicted objective, relative excess)] of the gaits whose objective exceeds the
    mean of two opposite same-class neighbours by more than tol, worst first.

    objective: (i, j) -> objective of the solved gaits; cls: (i, j) -> problem class.
    """
    out = []
    for (i, j), f in objective.items():
        preds = []
        for a, b in (((i - 1, j), (i + 1, j)), ((i, j - 1), (i, j + 1))):
            if all(n in objective and cls[n] == cls[(i, j)] for n in (a, b)):
                preds.append(0.5 * (objective[a] + objective[b]))
        if not preds:
            continue
        pred = min(preds)
        excess = (f - pred) / max(abs(pred), 1e-12)
        if excess > tol:
            out.append(((i, j), pred, excess))
    out.sort(key=lambda t: -t[2])
    return out


def smooth_outliers(coefs: dict, shape, threshold: float) -> dict:
    """{(i, j): deviation} of the gaits in coefs {(i, j): {field: array}} above threshold (0: none)."""
    if threshold <= 0 or not coefs:
        return {}
    solved = np.zeros(shape, bool)
    arr = {}
    for f in COEF_FIELDS:
        a = np.full(tuple(shape) + np.shape(next(iter(coefs.values()))[f]), np.nan)
        for ij, c in coefs.items():
            a[ij] = c[f]
            solved[ij] = True
        arr[f] = a
    sm = smoothness(arr, solved, threshold=threshold)
    return {ij: float(sm["deviation"][ij]) for ij in sm["outliers"]}


def _other_side_first(ij, warm_from, neighbours):
    """neighbours ordered for a smoothness re-solve: the one opposite to warm_from (the neighbour continuation
    started from) first, warm_from itself last."""
    if warm_from is None:
        return list(neighbours)
    opp = (2 * ij[0] - warm_from[0], 2 * ij[1] - warm_from[1])
    return sorted(neighbours, key=lambda n: (n == tuple(warm_from), n != opp))


def _rewrite_mirror(bd: Path, rec: GaitRecord, model) -> bool:
    """Rewrite the mirror image of rec at (vx, -vy) if that gait was made by mirroring rec's gait."""
    target = gait_path(bd, rec.vx, -rec.vy)
    if rec.vy == 0 or not target.exists():
        return False
    with _flock(bd / "locks" / f"{gait_stem(rec.vx, -rec.vy)}.lock"):
        src = GaitRecord.load(target).stats.get("mirrored_from")
        if src is None or abs(src[0] - rec.vx) > 1e-9 or abs(src[1] - rec.vy) > 1e-9:
            return False
        write_mirror(bd, rec, model, polish=True, replaced=True)
    return True


def polish(cfg: BuildConfig, tol: float | None = None, max_rounds: int | None = None, tries: int | None = None,
           progress: Callable[[str], None] | None = None, command: str | None = None) -> dict:
    """The polish stage alone on a finished (or partial) build of cfg, in this process; returns the
    assembled library's summary plus `polish` (see polish_gaits). tol / max_rounds / tries override the
    config's `polish:` entries (else PolishConfig's defaults); command is recorded in the library file."""
    from ..model.assets import file_hash

    t0, started = time.perf_counter(), _now()
    base = dataclasses.asdict(cfg.polish) if cfg.polish is not None else {}
    pcfg = polish_config(base, "polish options", "polish", tol=tol, max_rounds=max_rounds, tries=tries)
    model_hash = file_hash()
    bd = cfg.resolved_build_dir
    if not (bd / "build.json").exists():
        raise FileNotFoundError(f"{bd}: no build to polish (run `hzd gaits build {cfg.source or 'CONFIG'}` first)")
    bd = _open_build_dir(cfg, model_hash)
    with build_lock(bd):
        fr = Frontier(cfg.vx_axis, cfg.vy_axis, cfg.max_attempts)
        scan(fr, bd)
        p = polish_gaits(cfg, bd, fr, pcfg, progress)
        run = {"command": command, "started": started, "wall_seconds": time.perf_counter() - t0,
               "solved_before": len(fr.solved), "solved_this_run": 0, "attempts_this_run": p["attempts"],
               "workers": 1, "executor": "polish", "stages": {"polish": {"wall_seconds": p["wall_seconds"], "attempts": p["attempts"],
                                     "replaced": len(p["replaced"])}}}
        record_run(bd, run)
        summary = assemble(cfg, fr, bd, model_hash, run)
    summary["polish"] = p
    return summary


def polish_gaits(cfg: BuildConfig, bd: Path, fr: Frontier, pcfg: PolishConfig,
                 progress: Callable[[str], None] | None = None) -> dict:
    """Re-solve the outlier gaits of the scanned build fr in build directory bd (the caller holds its
    build lock), in this process; returns tol, rounds, attempts, replaced gaits (before/after objective),
    outliers_left, mirrors_resynced and wall_seconds. The library file is not written."""
    from ..model.assets import load_model

    tol, max_rounds, tries = pcfg.tol, pcfg.max_rounds, pcfg.tries
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    resynced = mirror_build_dir(bd, cfg.vx_axis, cfg.vy_axis, write_missing=False, progress=say)
    solve = resolve_solver(cfg.solver)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    objective, cls, mirrored, coefs, warm_of = {}, {}, set(), {}, {}
    for ij in fr.solved:
        rec = GaitRecord.load(gait_path(bd, *fr.speed(ij)))
        objective[ij], cls[ij] = float(rec.stats["objective"]), problem_class(rec)
        coefs[ij] = {f: np.asarray(getattr(rec, f)) for f in COEF_FIELDS}
        w = rec.meta.get("build_warm_from")
        warm_of[ij] = fr.index(*w) if w is not None else None
        if rec.stats.get("mirrored_from") is not None:
            mirrored.add(ij)
    shape = (len(cfg.vx_axis), len(cfg.vy_axis))
    smooth_before = smooth_outliers(coefs, shape, pcfg.smooth)
    model = load_model("flat")
    replaced, attempts, rounds = [], 0, 0
    for rounds in range(1, max_rounds + 1):
        changed = False
        todo = [o for o in find_outliers(objective, cls, tol) if o[0] not in mirrored]
        rough = {ij: d for ij, d in smooth_outliers(coefs, shape, pcfg.smooth).items()
                 if ij not in mirrored and ij not in {o[0] for o in todo}}
        say(f"polish round {rounds}: {len(todo)} outlier(s) " +
            ", ".join(f"{fr.speed(ij)} {objective[ij]:.4f} vs {p:.4f} (+{100 * e:.1f} %)" for ij, p, e in todo)
            + (f"; {len(rough)} smoothness outlier(s) " + ", ".join(f"{fr.speed(ij)} {d:.1f}" for ij, d in rough.items())
               if rough else ""))
        todo += [(ij, None, None) for ij in rough]
        for ij, pred, excess in todo:
            vx, vy = fr.speed(ij)
            sp = status_path(bd, vx, vy)
            tried = {tuple(a["warm_from"]) for a in read_status(sp).get("attempts", [])
                     if a.get("polish") and a.get("warm_from") is not None}
            sources = sorted((n for n in fr.neighbours(ij) if n in objective and cls[n] == cls[ij]
                              and fr.speed(n) not in tried), key=lambda n: objective[n])
            if ij in rough:
                sources = _other_side_first(ij, warm_of.get(ij), sources)
            sources = sources[:tries]
            best = None
            for n in sources:
                warm = list(fr.speed(n))
                att = {"attempt": len(read_status(sp).get("attempts", [])) + 1, "warm_from": warm, "polish": True,
                       "objective_before": objective[ij], "success": False, "replaced": False,
                       "worker": f"polish:{os.getpid()}", "started": _now()}
                t1 = time.perf_counter()
                try:
                    rec = solve(vx, vy, warm_start=GaitRecord.load(gait_path(bd, *warm)),
                                options=dict(cfg.solver_options))
                    st = rec.stats
                    att.update({k: st.get(k) for k in ("status", "iterations", "objective", "seconds",
                                                       "max_constraint_violation")})
                    att["success"], att["error"] = bool(st.get("success", False)), None
                    if att["success"] and (best is None or st["objective"] < best[0].stats["objective"]):
                        best = (rec, warm)
                except Exception as e:  # noqa: BLE001 (an attempt that fails leaves the gait as it was)
                    att["error"] = f"{type(e).__name__}: {e}"
                att["wall_seconds"], att["finished"] = time.perf_counter() - t1, _now()
                attempts += 1
                _append_attempt(sp, vx, vy, att)
                say(f"  ({vx:+.2f}, {vy:+.2f}) warm from {tuple(warm)}: {att.get('status') or att.get('error')} "
                    f"it={att.get('iterations')} obj={att.get('objective')} (was {objective[ij]:.4f})")
            better = best is not None and best[0].stats["objective"] < objective[ij] * (1 - tol / 10)
            if best is not None and not better and ij in rough and best[0].stats["objective"] <= objective[ij] * (1 + tol):
                trial = dict(coefs)
                trial[ij] = {f: np.asarray(getattr(best[0], f)) for f in COEF_FIELDS}
                dev_new = smooth_outliers(trial, shape, 1e-12).get(ij, 0.0)
                better = dev_new < 0.5 * rough[ij]
            if better:
                rec, warm = best
                rec.meta["build_warm_from"] = warm
                with _flock(bd / "locks" / f"{gait_stem(vx, vy)}.lock"):
                    rec.save(gait_path(bd, vx, vy))
                    st = read_status(sp)  # mark the attempt whose solution now is the gait
                    mine = [a for a in st["attempts"] if a.get("polish") and a.get("warm_from") == warm]
                    mine[-1]["replaced"] = True
                    _write_json_atomic(sp, st)
                say(f"  ({vx:+.2f}, {vy:+.2f}) replaced: objective {objective[ij]:.4f} -> "
                    f"{float(rec.stats['objective']):.4f} (warm from {tuple(warm)})")
                replaced.append({"vx": vx, "vy": vy, "objective_before": objective[ij],
                                 "objective_after": float(rec.stats["objective"]), "warm_from": warm,
                                 "predicted": pred, "mirror_rewritten": _rewrite_mirror(bd, rec, model)})
                objective[ij] = float(rec.stats["objective"])
                coefs[ij] = {f: np.asarray(getattr(rec, f)) for f in COEF_FIELDS}
                warm_of[ij] = fr.index(*warm)
                replaced[-1]["smooth_deviation_before"] = rough.get(ij)
                mi = fr.index(vx, -vy)
                if replaced[-1]["mirror_rewritten"] and mi is not None:
                    objective[mi] = objective[ij]
                    m_rec = GaitRecord.load(gait_path(bd, vx, -vy))
                    coefs[mi] = {f: np.asarray(getattr(m_rec, f)) for f in COEF_FIELDS}
                changed = True
        if not changed:
            break
    left = [{"vx": fr.speed(ij)[0], "vy": fr.speed(ij)[1], "objective": objective[ij], "predicted": p,
             "excess": e} for ij, p, e in find_outliers(objective, cls, tol)]
    smooth_left = smooth_outliers(coefs, shape, pcfg.smooth)
    return {"tol": tol, "max_rounds": max_rounds, "tries": tries, "rounds": rounds, "attempts": attempts,
            "smooth": pcfg.smooth,
            "smooth_outliers_before": [[*fr.speed(ij), d] for ij, d in smooth_before.items()],
            "smooth_outliers_left": [[*fr.speed(ij), d] for ij, d in smooth_left.items()],
            "replaced": replaced, "outliers_left": left, "mirrors_resynced": [list(v) for v in resynced],
            "wall_seconds": time.perf_counter() - t0}


__all__ = ["polish", "polish_gaits", "find_outliers", "problem_class", "smooth_outliers"]
