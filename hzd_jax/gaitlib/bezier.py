"""Bézier curves of degree M on the phase tau in [0, 1] (NumPy or JAX arrays).

    y(tau) = sum_k alpha[..., k] * C(M, k) tau^k (1 - tau)^(M - k),   alpha (..., M + 1)

The paper uses M = 6 (7 coefficients) for outputs, accelerations, pelvis position
and velocity, torques and forces. Derivatives are with respect to tau; divide by
the step duration (d tau/dt = 1/T) for time derivatives.
"""

from __future__ import annotations

from math import comb

import numpy as np

DEGREE = 6


def basis(tau, degree: int = DEGREE, xp=np):
    """Bernstein basis (..., degree + 1) at tau (...)."""
    tau = xp.asarray(tau)
    k = np.arange(degree + 1)
    c = np.array([comb(degree, int(i)) for i in k], dtype=float)
    t = tau[..., None]
    return xp.asarray(c) * t ** xp.asarray(k) * (1 - t) ** xp.asarray(degree - k)


def evaluate(alpha, tau, xp=np):
    """y(tau): alpha (..., M + 1) and scalar tau -> (...)."""
    M = alpha.shape[-1] - 1
    return (alpha * basis(tau, M, xp)).sum(-1)


def derivative_coefficients(alpha, xp=np):
    """Coefficients (..., M) of dy/dtau, a Bézier curve of degree M - 1."""
    M = alpha.shape[-1] - 1
    return M * (alpha[..., 1:] - alpha[..., :-1])


def evaluate_with_derivatives(alpha, tau, xp=np):
    """(y, dy/dtau, d2y/dtau2) at scalar tau, each (...)."""
    d1 = derivative_coefficients(alpha, xp)
    d2 = derivative_coefficients(d1, xp)
    return evaluate(alpha, tau, xp), evaluate(d1, tau, xp), evaluate(d2, tau, xp)


def fit(tau: np.ndarray, y: np.ndarray, degree: int = DEGREE) -> tuple[np.ndarray, float]:
    """Least-squares Bézier coefficients (..., degree + 1) of samples y (..., N) at tau (N,).

    Returns (alpha, max abs regression error over the samples).
    """
    A = basis(np.asarray(tau, float), degree)  # (N, M+1)
    y = np.asarray(y, float)
    flat = y.reshape(-1, y.shape[-1]).T  # (N, K)
    coef, *_ = np.linalg.lstsq(A, flat, rcond=None)
    alpha = coef.T.reshape(y.shape[:-1] + (degree + 1,))
    err = float(np.abs(A @ coef - flat).max()) if flat.size else 0.0
    return alpha, err
