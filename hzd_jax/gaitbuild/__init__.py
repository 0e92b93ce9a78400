"""Building the gait library (above the optimizer hzd_jax.gait and the contract hzd_jax.gaitlib): the
build config, continuation over the grid in parallel (build), mirror images (mirror), the polish stage
(polish); `hzd gaits build CONFIG` runs them all."""
