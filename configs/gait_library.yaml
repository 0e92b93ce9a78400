# The shipped gait library (issue 4; paper Sec. III-C): 19 x 9 = 171 gaits, in one command:
#   hzd gaits build configs/gait_library.yaml [--workers N] [--ray-address ADDR]
# solves vy >= 0 by continuation (95 gaits), mirrors them to vy < 0, solves what is left (mirror
# sources that failed), polishes (re-solves gaits left on a worse local optimum) and writes the
# library file. Resumable: run the same command again after an interruption.
# Relative paths are relative to this file's folder.
grid:
  vx: [-0.6, 1.2, 0.1]   # [min, max, step] forward speed [m/s]
  vy: [-0.4, 0.4, 0.1]   # [min, max, step] lateral speed [m/s]
solver: hzd_jax.gait.optimize:solve_gait
solver_options: {"ipopt.max_wall_time": 600}   # a stuck attempt becomes a retry from another neighbour
mirror: true             # solve vy >= 0; vy < 0 are their mirror images (hzd_jax.gaitbuild.mirror)
polish: {tol: 0.02, max_rounds: 4, tries: 2}   # hzd_jax.gaitbuild.polish
out: ../gaits/cassie_library.npz
build_dir: ../runs/gait_library.build   # per-gait files and status (runs/ is not committed)
workers: null            # default: one IPOPT process per core
max_attempts: 3          # warm starts from up to two neighbours, then a cold start
ray_address: null        # e.g. "auto" inside a Ray cluster
