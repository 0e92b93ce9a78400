# configs/tune_robust_cpu_stage3.yaml with random joystick schedules instead of constant commands (a new command in
# the library's box every second) and the tracking error weighted 1 per m/s, so that the objective sees what the
# nominal joystick scenario measures; fresh training draws (seed 37), the same validation seed:
#   hzd tune configs/tune_robust_cpu_stage3_joystick.yaml --out runs/tune_robust_cpu3j
name: tune_robust_cpu_stage3_joystick
start: robust_push
params:
  controller.kp_scale: {low: 0.5, high: 3.0, scale: log}
  controller.kd_scale: {low: 0.5, high: 4.0, scale: log}
  controller.fp_kp[y]: {low: 0.02, high: 0.4, scale: linear}     # s; default 0.10
  controller.fp_kd[y]: {low: 0.02, high: 0.5, scale: linear}     # s; default 0.20
  controller.ff_adapt_gain: {low: 0.5, high: 16.0, scale: log}    # 1/s; robust_push 4
  controller.step_rate_gain: {low: 0.3, high: 5.0, scale: log}    # s/m; robust_push 1.5
perturbations:
  fixed:
    terrain.kind: flat
    push.time: 1.5            # s
    push.duration: 0.1        # s
  joystick: {hold: 1.0, vx: [-0.3, 0.9], vy: [-0.2, 0.2]}     # m/s; a new command every second
  random:
    n: 1
    axes:
      push.force: {dist: uniform, low: 0, high: 200}                 # N for 0.1 s (0 .. 20 N s)
      push.direction: {dist: uniform, low: 0, high: 360}
      push.phase: {dist: uniform, low: 0.0, high: 0.9}
      plant.mass_scale: {dist: uniform, low: 0.8, high: 1.2}
      plant.motor_scale: {dist: uniform, low: 0.8, high: 1.2}
      plant.inertia_scale: {dist: uniform, low: 0.8, high: 1.2}
      plant.spring_scale: {dist: uniform, low: 0.8, high: 1.2}
      plant.friction: {dist: uniform, low: 0.4, high: 1.2}
      sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.002}
      sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
      sensing.delay: {dist: randint, low: 0, high: 4}
objective:
  time_frac: 1.0      # smooth survival: time survived / horizon
  survived: 0.5
  vel_rmse: 1.0       # per m/s of tracking error
  torque_rms: 0.0
  cot: 0.0
optimizer:
  name: adam
  learning_rate: 0.3                  # in the scaled space z (logit of the position in [low, high])
  options: {b1: 0.5}
  schedule: {kind: cosine, alpha: 0.2}
  pairs: 4
  perturbations: 8
  iterations: 8
  horizon: 3.0                        # s
  sigma: 0.3
  seed: 37
validation:
  n: 32
  seed: 1019
  every: 4
  horizon: 6.0
envelope:
  sweep: configs/walk_envelope_cpu.yaml   # start vs best, one factor at a time (56 rollouts x 10 s)
