"""The controller's nominal model in JAX (jittable, vmappable; no casadi, no MuJoCo at trace time).

Built once from a compiled MuJoCo model; the tree's arrays are static NumPy
constants folded into the traced functions. Float32 or float64 follows the inputs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from .outputs import Outputs
from .tree import JaxOps as O
from .tree import Tree, bias_force, forward_kinematics, qpos_rate_map, rnea, site_pose


class JaxModel:
    """Pure functions of (qpos, qvel) for one tree. Hashable by identity (use as a static arg)."""

    def __init__(self, tree: Tree):
        self.tree = tree
        self._outputs = Outputs(tree)
        self.B = jnp.asarray(tree.B())

    # -------- kinematics --------
    def G(self, qpos):
        """(nq, nv) map from qvel to dqpos/dt."""
        return qpos_rate_map(O, qpos, self.tree.nv)

    def site_pos(self, qpos, name: str):
        fk = forward_kinematics(self.tree, O, qpos)
        return site_pose(self.tree, O, fk, name)[0]

    def site_jac(self, qpos, name: str):
        """(3, nv) translational Jacobian of a site w.r.t. qvel."""
        return jax.jacfwd(lambda q: self.site_pos(q, name))(qpos) @ self.G(qpos)

    # -------- outputs --------
    def outputs(self, qpos, stance_left):
        """y^a(q) (9,) for stance left (stance_left True) or right (traced bool ok)."""
        yl = self._outputs.actual(O, qpos, "left")
        yr = self._outputs.actual(O, qpos, "right")
        return jnp.where(stance_left, yl, yr)

    def outputs_jacobian(self, qpos, stance_left):
        """dy^a/dq (9, nv), acting on qvel."""
        return jax.jacfwd(self.outputs)(qpos, stance_left) @ self.G(qpos)

    # -------- dynamics --------
    def mass_matrix(self, qpos):
        """D(q) (nv, nv) incl. armature."""
        nv = self.tree.nv
        zero = jnp.zeros(nv, qpos.dtype)
        tau = lambda a: rnea(self.tree, O, qpos, zero, a, gravity=False)  # noqa: E731
        return jax.jacfwd(tau)(zero) + jnp.diag(jnp.asarray(self.tree.armature, qpos.dtype))

    def bias(self, qpos, qvel):
        """H(q, qd) (nv,): Coriolis + gravity - passive."""
        return bias_force(self.tree, O, qpos, qvel)


def jax_model_from_mjmodel(m) -> JaxModel:
    from .tree import tree_from_mjmodel

    return JaxModel(tree_from_mjmodel(m))


__all__ = ["JaxModel", "jax_model_from_mjmodel"]
