# The shipped grid with the stance leg held shorter than the shipped gaits' 0.87-0.92 m (stance leg length in
# 0.80-0.86 m, Table I's bounds otherwise): a second library, bent-kneed, that leaves the knee travel away
# from its straight stop; for measuring a controller on a library it was not tuned on (docs/results.md).
#   hzd gaits build configs/gait_library_bent.yaml
grid:
  vx: [-0.6, 1.2, 0.1]
  vy: [-0.4, 0.4, 0.1]
solver: hzd_jax.gait.optimize:solve_gait
solver_options:
  "ipopt.max_wall_time": 600
  stance_leg_length: [0.80, 0.86]
mirror: true
polish: null
out: ../runs/bent/cassie_library_bent.npz
build_dir: ../runs/bent/build
workers: null
max_attempts: 3
ray_address: null
