# A CPU-sized tuning run: the output PD gain scales and a few elements from the paper's gains, on the
# perturbations of walk_robustness_cpu.yaml (every mismatch at once, rough ground), validated on 48
# held-out draws. 8 pairs x 6 draws x 3 s = 102 rollouts per iteration.
#   hzd tune configs/tune_robust_cpu.yaml --out runs/tune_robust_cpu --resume
# Reference: hzd_jax/tune/README.md.
name: tune_robust_cpu
start: paper     # the lab's preset (start values of every parameter), or a parameter file, e.g. runs/x/best_params.json
params:
  controller.kp_scale: {low: 0.5, high: 3.0, scale: log}
  controller.kd_scale: {low: 0.5, high: 4.0, scale: log}
  controller.kd[pelvis_roll]: {low: 3.0, high: 48.0, scale: log}       # N m s per rad; paper 12
  controller.kd[swing_hip_roll]: {low: 1.0, high: 16.0, scale: log}    # paper 4
  controller.fp_kp[y]: {low: 0.02, high: 0.3, scale: linear}           # s; paper 0.10
  controller.fp_kd[y]: {low: 0.05, high: 0.5, scale: linear}           # s; paper 0.20
perturbations:
  sweep: configs/walk_robustness_cpu.yaml   # its fixed / grid / random axes, drawn with the tuner's seeds
  commands: [[0.0, 0.0], [0.6, 0.0]]        # m/s
objective:
  time_frac: 1.0      # smooth survival: time survived / horizon
  survived: 0.0
  vel_rmse: 0.2       # per m/s of tracking error
  torque_rms: 0.0
  cot: 0.0
optimizer:
  name: adam
  learning_rate: 0.2                  # in the scaled space z (logit of the position in [low, high])
  schedule: {kind: cosine, alpha: 0.1}
  pairs: 8
  perturbations: 6
  iterations: 20
  horizon: 3.0                        # s
  sigma: 0.3
  seed: 19
validation:
  n: 48
  seed: 1019
  every: 5
