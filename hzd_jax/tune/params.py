"""The bounded parameterization: each tuned parameter is an unconstrained z in R, mapped by a sigmoid
onto [low, high] in linear or log space, so every iterate lies inside the bounds without clipping.

    s = sigmoid(z) in [0, 1]
    linear:  x = (1 - s) low + s high
    log:     x = low^(1 - s) high^s        (= exp((1 - s) log low + s log high))

and back z = logit(s) with s = (x - low) / (high - low), resp. (log x - log low) / (log high - log low).
"""

from __future__ import annotations

import dataclasses

import numpy as np


def _sigmoid(z: np.ndarray) -> np.ndarray:
    """1 / (1 + exp(-z)) without overflow for large |z|."""
    z = np.asarray(z, np.float64)
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


@dataclasses.dataclass(frozen=True)
class ParamSpace:
    """The tuned parameters, in config order.

    names: (d,) parameter names; low, high: (d,) bounds of the natural values; log: (d,) bool, log scale.
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    log: np.ndarray

    @classmethod
    def from_config(cls, cfg) -> "ParamSpace":
        """From a TuneConfig's `params` section."""
        ps = cfg.params
        return cls(names=tuple(ps), low=np.array([p.low for p in ps.values()], np.float64),
                   high=np.array([p.high for p in ps.values()], np.float64),
                   log=np.array([p.scale == "log" for p in ps.values()]))

    @property
    def dim(self) -> int:
        return len(self.names)

    def to_natural(self, z) -> np.ndarray:
        """(..., d) unconstrained z -> (..., d) natural values in [low, high]."""
        s = _sigmoid(z)
        lin = (1.0 - s) * self.low + s * self.high
        lo_l, hi_l = np.where(self.log, self.low, 1.0), np.where(self.log, self.high, 1.0)
        lg = lo_l ** (1.0 - s) * hi_l ** s  # exactly low at s = 0 and high at s = 1
        x = np.where(self.log, lg, lin)
        # only the last ulp of float rounding in between; the map itself is onto [low, high]
        return np.minimum(np.maximum(x, self.low), self.high)

    def to_z(self, x) -> np.ndarray:
        """(..., d) natural values strictly inside (low, high) -> (..., d) z (ValueError outside)."""
        x = np.asarray(x, np.float64)
        ok = (x > self.low) & (x < self.high)
        if not np.all(ok):
            bad = [self.names[i] for i in np.nonzero(~np.all(ok.reshape(-1, self.dim), axis=0))[0]]
            raise ValueError(f"values outside their open bounds (low, high): {bad}")
        lo = np.where(self.log, np.log(np.where(self.log, self.low, 1.0)), self.low)
        hi = np.where(self.log, np.log(np.where(self.log, self.high, 1.0)), self.high)
        xs = np.where(self.log, np.log(np.where(self.log, x, 1.0)), x)
        s = (xs - lo) / (hi - lo)
        return np.log(s) - np.log1p(-s)

    def as_dict(self, x) -> dict[str, np.ndarray]:
        """(C, d) or (d,) natural values -> name -> (C,) or scalar."""
        x = np.asarray(x, np.float64)
        return {n: x[..., i] for i, n in enumerate(self.names)}
