"""Smoothness of a gait library across grid neighbours (NumPy only).

A gait's *deviation* is how far its coefficients lie from what its neighbours interpolate, in units of
the library's typical neighbour-to-neighbour change:

    dev(i, j) = max over fields f in COEF_FIELDS of  min over axes a of  |c_f(i, j) - (c_f(n-) + c_f(n+)) / 2| / s_f

where n-, n+ are the two opposite neighbours of (i, j) along axis a (both solved; an axis without
both is skipped, so edge gaits are judged along the axis they lie on), |.| is the RMS over the
field's entries, and s_f the median over all neighbour pairs of the grid of |c_f(a) - c_f(b)|. The
midpoint of two opposite neighbours is linear interpolation, exact to second order for a smooth
map: a smooth grid gives dev well below 1 (the shipped library's median is 0.33, its 90th percentile 1.2), a gait on another
local optimum deviates by several neighbour steps. Taking the lower of the two axes' deviations
keeps a true kink of the map along one axis (vy = 0, where the one-domain gaits meet the two-domain
ones) from flagging a gait that is smooth along the other. The objective's deviation is reported
alongside (relative to the neighbours' mean, same problem class only, as in the polish stage).
An *outlier* is a gait with dev > DEFAULT_THRESHOLD.
"""

from __future__ import annotations

import numpy as np

from .record import COEF_FIELDS

#: Deviation (in typical neighbour steps) above which a gait is a smoothness outlier.
DEFAULT_THRESHOLD = 2.0


def _rms(a, axis):
    return np.sqrt(np.mean(a ** 2, axis=axis))


def neighbour_scale(c: np.ndarray, solved: np.ndarray) -> float:
    """Median over all grid neighbour pairs (both solved) of the RMS difference of coefficient array
    c (n_vx, n_vy, ...); 1.0 if the grid has no pair (or the median is 0)."""
    flat = c.reshape(c.shape[0], c.shape[1], -1)
    d = []
    for ax in (0, 1):
        a, b = (flat[:-1], flat[1:]) if ax == 0 else (flat[:, :-1], flat[:, 1:])
        ok = (solved[:-1] & solved[1:]) if ax == 0 else (solved[:, :-1] & solved[:, 1:])
        d.append(_rms(a - b, -1)[ok])
    d = np.concatenate(d) if d else np.zeros(0)
    s = float(np.median(d)) if d.size else 0.0
    return s if s > 0 else 1.0


def axis_deviation(c: np.ndarray, solved: np.ndarray) -> np.ndarray:
    """(n_vx, n_vy, 2) RMS distance of c (n_vx, n_vy, ...) from the midpoint of its two opposite
    neighbours along vx (last index 0) and vy (1); NaN where an axis lacks a solved neighbour pair."""
    n, m = solved.shape
    flat = c.reshape(n, m, -1)
    out = np.full((n, m, 2), np.nan)
    ok = np.zeros((n, m), bool)
    ok[1:-1] = solved[:-2] & solved[2:] & solved[1:-1]
    mid = np.zeros_like(flat)
    mid[1:-1] = 0.5 * (flat[:-2] + flat[2:])
    out[..., 0] = np.where(ok, _rms(flat - mid, -1), np.nan)
    ok = np.zeros((n, m), bool)
    ok[:, 1:-1] = solved[:, :-2] & solved[:, 2:] & solved[:, 1:-1]
    mid = np.zeros_like(flat)
    mid[:, 1:-1] = 0.5 * (flat[:, :-2] + flat[:, 2:])
    out[..., 1] = np.where(ok, _rms(flat - mid, -1), np.nan)
    return out


def smoothness(coefs: dict, solved, objective=None, problem_class=None,
               threshold: float = DEFAULT_THRESHOLD) -> dict:
    """The smoothness criterion of a library grid.

    coefs: field -> (n_vx, n_vy, ...) coefficient arrays (any subset of COEF_FIELDS, NaN where unsolved);
    solved: (n_vx, n_vy) bool; objective: (n_vx, n_vy) NLP objectives (optional); problem_class:
    (n_vx, n_vy) labels (e.g. the one-domain vy = 0 gaits vs the rest; optional, default all equal).
    Returns deviation (n_vx, n_vy) [neighbour steps] (NaN where no axis has a neighbour pair),
    worst_field (n_vx, n_vy) str, field_deviation {field: (n_vx, n_vy)}, objective_deviation
    (n_vx, n_vy) [relative] (NaN without objective), scale {field: s_f}, threshold and outliers
    [(i, j), ...] (deviation > threshold, worst first).
    """
    solved = np.asarray(solved, bool)
    fields = [f for f in COEF_FIELDS if f in coefs]
    if not fields:
        raise ValueError(f"smoothness: no coefficient field among {list(coefs)}; expected some of {COEF_FIELDS}")
    per, scale = {}, {}
    for f in fields:
        c = np.asarray(coefs[f], float)
        scale[f] = neighbour_scale(c, solved)
        ad = axis_deviation(c, solved) / scale[f]
        with np.errstate(all="ignore"):
            per[f] = np.where(np.isnan(ad).all(-1), np.nan, np.nanmin(np.where(np.isnan(ad), np.inf, ad), -1))
    stack = np.stack([per[f] for f in fields])
    with np.errstate(all="ignore"):
        dev = np.where(np.isnan(stack).all(0), np.nan, np.nanmax(np.where(np.isnan(stack), -np.inf, stack), 0))
        worst = np.array(fields, dtype=object)[np.argmax(np.where(np.isnan(stack), -np.inf, stack), 0)]
    worst = np.where(np.isnan(dev), "", worst).astype(str)
    obj_dev = np.full(solved.shape, np.nan)
    if objective is not None:
        f = np.asarray(objective, float)
        cls = np.zeros(solved.shape, int) if problem_class is None else np.asarray(problem_class)
        n, m = solved.shape
        for i in range(n):
            for j in range(m):
                if not solved[i, j]:
                    continue
                preds = [0.5 * (f[a] + f[b]) for a, b in (((i - 1, j), (i + 1, j)), ((i, j - 1), (i, j + 1)))
                         if all(0 <= p[0] < n and 0 <= p[1] < m and solved[p] and cls[p] == cls[i, j] for p in (a, b))]
                if preds:
                    obj_dev[i, j] = min(((f[i, j] - p) / max(abs(p), 1e-12) for p in preds), key=abs)
    idx = [(int(i), int(j)) for i, j in zip(*np.nonzero(np.nan_to_num(dev, nan=-1.0) > threshold))]
    idx.sort(key=lambda ij: -dev[ij])
    return {"deviation": dev, "worst_field": worst, "field_deviation": per, "objective_deviation": obj_dev,
            "scale": scale, "threshold": float(threshold), "outliers": idx}


__all__ = ["smoothness", "axis_deviation", "neighbour_scale", "DEFAULT_THRESHOLD"]
