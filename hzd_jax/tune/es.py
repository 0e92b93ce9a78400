"""The evolution-strategies gradient estimate (antithetic pairs, centred-rank fitness shaping).

With eps_i ~ N(0, I_d), i = 1..n, the candidates z + sigma eps_i and z - sigma eps_i are evaluated on the
same perturbation draws (common random numbers), giving fitness F+_i, F-_i. The Gaussian-smoothed
fitness J(z) = E[F(z + sigma eps)] has the gradient

    grad J(z) = E[(F(z + sigma eps) - F(z - sigma eps)) eps] / (2 sigma)
             ~= sum_i (F+_i - F-_i) eps_i / (2 n sigma),

here evaluated on the centred ranks of the 2n values instead of F itself (ranks in [-1/2, 1/2], ties
averaged). The optimizer minimizes, so the returned gradient is that of the loss -J.

Everything is NumPy and deterministic given (seed, iteration).
"""

from __future__ import annotations

import numpy as np

#: Domain tags of the seed streams derived from the optimizer seed.
NOISE_TAG, TRAIN_TAG = 0, 1


def noise(seed: int, iteration: int, pairs: int, dim: int) -> np.ndarray:
    """(pairs, dim) eps ~ N(0, I) of one iteration (a pure function of seed and iteration)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(iteration), NOISE_TAG]))
    return rng.standard_normal((pairs, dim))


def train_seed(seed: int, iteration: int) -> int:
    """The seed of an iteration's training perturbation draws (32 bit, a pure function of seed and iteration)."""
    return int(np.random.SeedSequence([int(seed), int(iteration), TRAIN_TAG]).generate_state(1, np.uint32)[0])


def population(z: np.ndarray, eps: np.ndarray, sigma: float) -> np.ndarray:
    """(2 n + 1, d) candidates: z + sigma eps_1..n, z - sigma eps_1..n, then z itself."""
    z = np.asarray(z, np.float64)
    return np.concatenate([z + sigma * eps, z - sigma * eps, z[None]], axis=0)


def centred_ranks(x: np.ndarray) -> np.ndarray:
    """(m,) values -> (m,) ranks scaled to [-1/2, 1/2] (0 for m = 1), tied values sharing their mean rank."""
    x = np.asarray(x, np.float64)
    m = x.size
    if m == 1:
        return np.zeros(1)
    r = np.empty(m)
    r[np.argsort(x, kind="stable")] = np.arange(m, dtype=np.float64)
    _, inv, counts = np.unique(x, return_inverse=True, return_counts=True)
    r = (np.bincount(inv, weights=r) / counts)[inv]
    return r / (m - 1) - 0.5


def loss_gradient(eps: np.ndarray, f_plus: np.ndarray, f_minus: np.ndarray, sigma: float,
                  shaping: str = "centred_rank") -> np.ndarray:
    """(d,) ES estimate of the gradient of the loss -J(z) (see the module docstring).

    eps: (n, d) the pairs' noise; f_plus, f_minus: (n,) fitness (higher is better) of z +- sigma eps_i;
    shaping: 'centred_rank' (ranks of the 2n values) or 'none' (raw fitness: unbiased for grad J).
    """
    f_plus, f_minus = np.asarray(f_plus, np.float64), np.asarray(f_minus, np.float64)
    n = len(f_plus)
    if shaping == "centred_rank":
        r = centred_ranks(np.concatenate([f_plus, f_minus]))
        f_plus, f_minus = r[:n], r[n:]
    elif shaping != "none":
        raise ValueError(f"unknown fitness shaping {shaping!r}; expected 'centred_rank' or 'none'")
    grad_j = (f_plus - f_minus) @ np.asarray(eps, np.float64) / (2.0 * n * sigma)
    return -grad_j
