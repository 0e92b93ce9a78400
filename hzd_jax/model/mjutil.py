"""Small helpers around MuJoCo C (dense views of sparse data, Jacobians)."""

from __future__ import annotations

import numpy as np


def tendon_jacobian(m, d) -> np.ndarray:
    """Dense tendon Jacobian (ntendon, nv); MuJoCo keeps ten_J sparse (pattern in the model)."""
    import mujoco

    J = np.zeros((m.ntendon, m.nv))
    if m.ntendon:
        mujoco.mju_sparse2dense(J, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    return J


def full_mass_matrix(m, d) -> np.ndarray:
    """Dense joint-space inertia (nv, nv) incl. armature (needs mj_forward or mj_crb first)."""
    import mujoco

    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M
