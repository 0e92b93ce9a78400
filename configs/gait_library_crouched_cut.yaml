# A CPU-sized cut of configs/gait_library_crouched.yaml (same options and build directory, so the full
# build resumes from it): vx -0.2..0.6, vy -0.2..0.2 (45 gaits), enough for configs/walk_envelope_cpu.yaml's
# commands (vx 0, 0.6) and the in_place / forward_0.5 scenarios; no polish.
#   hzd gaits build configs/gait_library_crouched_cut.yaml
grid:
  vx: [-0.2, 0.6, 0.1]
  vy: [-0.2, 0.2, 0.1]
solver: hzd_jax.gait.optimize:solve_gait
solver_options:
  "ipopt.max_wall_time": 600
  pelvis_height_max: 0.88
  stance_leg_length: [0.70, 0.80]
  pelvis_pitch_max: 0.05
  step_width: [0.18, 0.35]
mirror: true
polish: null
out: ../runs/crouched/cassie_library_crouched_cut.npz
build_dir: ../runs/crouched/build
workers: null
max_attempts: 3
ray_address: null
