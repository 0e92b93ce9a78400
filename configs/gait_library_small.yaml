# A 3 x 3 corner of the library around (0, 0) (9 gaits) with the project's optimizer: a quick
# real build for measuring per-gait solve times on a small machine.
#   python -m benchmarks.library_build --config configs/gait_library_small.yaml
# Relative paths are relative to this file's folder; the output stays out of gaits/.
grid:
  vx: [-0.1, 0.1, 0.1]
  vy: [-0.1, 0.1, 0.1]
solver: hzd_jax.gait.optimize:solve_gait
solver_options: {}
out: ../runs/gait_library_small.npz   # build directory: ../runs/gait_library_small.npz.build
workers: null
max_attempts: 3
