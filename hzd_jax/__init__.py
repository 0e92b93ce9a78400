"""hzd_jax: compliant HZD walking for Cassie, gait library and robustness lab."""

from ._quiet import install as _quiet_mjx_import

_quiet_mjx_import()  # before anything imports mujoco.mjx: its "Failed to import warp" lines
