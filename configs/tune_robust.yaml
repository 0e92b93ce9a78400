# Robustness tuning, GPU-sized: the output PD gain scales and the foot-placement gains of the paper's
# controller, trained on every mismatch at once (mass and motor strength both ways, pushes, springs,
# friction, delay, noise) on flat ground over the library's speeds (the rough-terrain envelope then
# judges terrain); 32 pairs x 64 draws x 5 s = 4160 rollouts per iteration.
#   hzd tune configs/tune_robust.yaml --out runs/tune_robust --resume
# The tuned set is then judged on held-out draws (configs/walk_robustness_holdout.yaml) and on the envelope
# (configs/walk_envelope.yaml with controller.params_file = runs/tune_robust/best_params.json).
name: tune_robust
start: paper
params:
  controller.kp_scale: {low: 0.5, high: 3.0, scale: log}
  controller.kd_scale: {low: 0.5, high: 4.0, scale: log}
  controller.fp_kp[x]: {low: 0.02, high: 0.4, scale: linear}     # s; default 0.10
  controller.fp_kp[y]: {low: 0.02, high: 0.4, scale: linear}     # s; default 0.10
  controller.fp_kd[x]: {low: 0.02, high: 0.5, scale: linear}     # s; default 0.15
  controller.fp_kd[y]: {low: 0.02, high: 0.5, scale: linear}     # s; default 0.20
perturbations:
  fixed:
    terrain.kind: flat
    push.time: 1.5            # s
    push.duration: 0.1        # s
  grid:
    command.vx: [-0.3, 0.0, 0.3, 0.6, 0.9]
    command.vy: [-0.2, 0.0, 0.2]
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
  time_frac: 1.0      # smooth survival
  survived: 0.5
  vel_rmse: 0.2       # per m/s of tracking error
  torque_rms: 0.0
  cot: 0.0
optimizer:
  name: adam
  learning_rate: 0.25
  options: {b1: 0.5}
  schedule: {kind: cosine, alpha: 0.2}
  pairs: 32
  perturbations: 64
  iterations: 12
  horizon: 5.0
  sigma: 0.3
  seed: 19
validation:
  n: 256
  seed: 1019
  every: 4
  horizon: 10.0
envelope:
  sweep: configs/walk_envelope.yaml       # start vs best, one factor at a time (3078 rollouts x 10 s)
