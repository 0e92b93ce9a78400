"""Floating-base inverse dynamics by orthogonal decomposition (paper eq. 17-20, Mistry et al.).

    J^T = Q [R; 0]                              (17)  Q (nv, nv) orthogonal, R (k, k)
    S_u Q^T [D qdd + H] = S_u Q^T B u           (19)  S_u = [0 I] picks the rows of Q^T
                                                      that span the null space of J
    u_ff = (S_u Q^T B)^+ S_u Q^T [D qdd^d + H]  (20)

S_u Q^T B is (nv - k, nu); with the 11 constraints of Sec. IV-A and the 22-dof
model it is 11 x 10, so (20) is a least-squares solve. The constraint wrench is
    lambda = R^-1 Q_c^T (D qdd + H - B u).

How it is computed: one Householder QR (LAPACK/cuSOLVER geqrf) of the augmented
matrix M = [J^T | B | D qdd + H]. Its first k reflectors are eq. 17's Q^T (they
triangularize J^T and carry Q^T into the other columns); the next nu reflectors
are the QR of S_u Q^T B, the least-squares solve of eq. 20; the last column then
holds the reflected right-hand side. So with R_M = qr(M, mode="r"),
    R_M[:k+nu, :k+nu] [lambda; u] = R_M[:k+nu, k+nu]
is one back substitution for both, and Q is never formed. These are exactly the
numbers of eq. 17-20 (the least squares over the null space, lambda from the
constrained rows). Why not two QRs with explicit Q factors: forming Q
(orgqr / householder_product) was about a third of a batched GPU control step
(benchmarks/controller_profile.py; docs/results.md, "Throughput").
Pure functions of arrays; float32 or float64 follows the inputs; matmuls at
HIGHEST precision (TF32 on GPUs would spoil the decomposition, docs/pitfalls.md).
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
    return feedforward_rhs(_mm(D, qdd) + H, B, J)


def feedforward_rhs(rhs, B, J):
    """`feedforward` with its right-hand side rhs = D qdd + H (nv,) given (NominalModel.inverse_dynamics
    computes it without forming D)."""
    k, nu = J.shape[0], B.shape[1]
    n = k + nu
    R = jnp.linalg.qr(jnp.concatenate([J.T, B, rhs[:, None]], axis=1), mode="r")
    sol = solve_triangular(R[:n, :n], R[:n, n], lower=False)
    return sol[k:], sol[:k]


def min_norm_solve(A, b):
    """pinv(A) b for a wide A (m, n), m <= n, of full row rank: x = A^T w with (A A^T) w = b.

    The Gram matrix A A^T (m, m) is symmetric positive definite, so Gauss-Jordan elimination without
    pivoting is stable on it; the m steps are unrolled (one small fused kernel each, kept apart by an
    optimization barrier so that XLA does not fuse them into one kernel that recomputes every step).
    It squares A's condition number: eq. 21's dy/dq_m has cond 7-12 at random states near standing
    (float32 error 5e-7 relative, the same as a QR; tests/test_control_model.py). Written this way
    because on a CPU each LAPACK call (geqrf, trsv) costs 2-9 us of a ~100 us one-robot step, and
    A A^T as a product of two (m, n) matrices would be a library GEMM too: both are elementwise here.
    """
    m = A.shape[0]
    G = jnp.sum(A[:, None, :] * A[None, :, :], axis=-1)  # A A^T
    M = jnp.concatenate([G, b[:, None]], axis=1)
    for j in range(m):
        row = M[j] / M[j, j]
        M = (M - M[:, j:j + 1] * row[None, :]).at[j].set(row)
        M = jax.lax.optimization_barrier(M)
    return jnp.sum(A * M[:, m][:, None], axis=0)  # A^T w


__all__ = ["feedforward", "feedforward_rhs", "min_norm_solve"]
