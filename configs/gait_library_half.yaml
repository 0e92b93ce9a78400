# The vy >= 0 half of the shipped library (95 gaits): the other half is its mirror image.
#   hzd gaits build configs/gait_library_half.yaml && python -m hzd_jax.gaitlib.symmetry runs/gait_library.build
#   && hzd gaits build configs/gait_library.yaml   (finds all 171 solved and assembles gaits/cassie_library.npz)
grid:
  vx: [-0.6, 1.2, 0.1]   # [min, max, step] forward speed [m/s]
  vy: [0.0, 0.4, 0.1]    # vy >= 0 only; vy < 0 by symmetry (hzd_jax.gaitlib.symmetry)
solver: hzd_jax.gait.optimize:solve_gait
solver_options: {"ipopt.max_wall_time": 600}   # a stuck attempt becomes a retry from another neighbour
out: ../runs/gait_library_half.npz
build_dir: ../runs/gait_library.build   # per-gait files and status (runs/ is not committed)
workers: null            # default: one IPOPT process per core
max_attempts: 3          # warm starts from up to two neighbours, then a cold start
ray_address: null        # e.g. "auto" inside a Ray cluster
