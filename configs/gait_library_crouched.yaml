# A crouched gait library (issue 25, the gaits' posture): the shipped library's grid and build
# (configs/gait_library.yaml) with the posture of the authors' published library for the same
# robot: pelvis <= 0.88 m (Table I only asks >= 0.80 m), stance leg length 0.70-0.80 m, pelvis
# pitch within +-0.05 rad, step width >= 0.18 m (Table I: 0.14-0.35 m). In one command:
#   hzd gaits build configs/gait_library_crouched.yaml
# Resumable. The output is not the shipped library; runs/ is not committed.
grid:
  vx: [-0.6, 1.2, 0.1]
  vy: [-0.4, 0.4, 0.1]
solver: hzd_jax.gait.optimize:solve_gait
solver_options:          # ProblemOptions fields (hzd_jax/gait/problem.py) and IPOPT options
  "ipopt.max_wall_time": 600
  pelvis_height_max: 0.88
  stance_leg_length: [0.70, 0.80]
  pelvis_pitch_max: 0.05
  step_width: [0.18, 0.35]
mirror: true
polish: {tol: 0.02, max_rounds: 4, tries: 2}
out: ../runs/crouched/cassie_library_crouched.npz
build_dir: ../runs/crouched/build
workers: null
max_attempts: 3
ray_address: null
