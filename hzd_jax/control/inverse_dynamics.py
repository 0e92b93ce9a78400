"""Floating-base inverse dynamics by orthogonal decomposition (paper eq. 17-20, Mistry et al.).

    J^T = Q [R; 0]                              (17)  Q (nv, nv) orthogonal, R (k, k)
    S_u Q^T [D qdd + H] = S_u Q^T B u           (19)  S_u = [0 I] picks the rows of Q^T
                                                      that span the null space of J
    u_ff = (S_u Q^T B)^+ S_u Q^T [D qdd^d + H]  (20)

S_u Q^T B is (nv - k, nu); with the 11 constraints of Sec. IV-A and the 22-dof
model it is 11 x 10, so (20) is a least-squares solve, done here by a second
(thin) QR instead of an SVD pseudo-inverse (same solution at full column rank).
The constraint wrench follows from the constrained rows:
    lambda = R^-1 Q_c^T (D qdd + H - B u).
Pure functions of arrays; float32 or float64 follows the inputs; matmuls at
HIGHEST precision (TF32 on GPUs would spoil the decomposition, PITFALLS.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.linalg import solve_triangular

_HI = jax.lax.Precision.HIGHEST


def _mm(a, b):
    return jnp.matmul(a, b, precision=_HI)


def feedforward(D, H, B, J, qdd):
    """(u_ff (nu,), lam (k,)) of eq. 20 for D (nv, nv), H (nv,), B (nv, nu), J (k, nv), qdd (nv,).

    u_ff in the units of B's columns (motor torque when B holds the gear ratios).
    """
    k = J.shape[0]
    Q, R = jnp.linalg.qr(J.T, mode="complete")  # (nv, nv), (nv, k)
    Qc, Qu = Q[:, :k], Q[:, k:]
    rhs = _mm(D, qdd) + H
    A = _mm(Qu.T, B)  # S_u Q^T B  (nv-k, nu)
    b = _mm(Qu.T, rhs)
    Qa, Ra = jnp.linalg.qr(A)  # thin: (nv-k, nu), (nu, nu)
    u = solve_triangular(Ra, _mm(Qa.T, b), lower=False)
    lam = solve_triangular(R[:k], _mm(Qc.T, rhs - _mm(B, u)), lower=False)
    return u, lam


def min_norm_solve(A, b):
    """pinv(A) b for a wide A (m, n), m <= n, of full row rank, by QR of A^T (the minimum-norm solution)."""
    Q, R = jnp.linalg.qr(A.T)  # (n, m), (m, m)
    return _mm(Q, solve_triangular(R.T, b, lower=True))


__all__ = ["feedforward", "min_norm_solve"]
