# Held-out judge of tuned parameters: configs/tune_robust.yaml's perturbation distribution (every mismatch
# at once, both ways, flat ground) drawn with a seed the tuner never used, 10 s per rollout: 15 speeds x 64 = 960 rollouts.
#   hzd sweep configs/walk_robustness_holdout.yaml --out runs/holdout_paper
#   hzd sweep configs/walk_robustness_holdout.yaml --out runs/holdout_tuned   (with controller.params_file set)
#   hzd compare runs/holdout_paper runs/holdout_tuned
name: walk_robustness_holdout
seed: 7
duration: 10.0
chunk_size: 960
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
fixed:
  terrain.kind: flat
  push.time: 1.5
  push.duration: 0.1
grid:
  command.vx: [-0.3, 0.0, 0.3, 0.6, 0.9]
  command.vy: [-0.2, 0.0, 0.2]
random:
  n: 64
  axes:
    push.force: {dist: uniform, low: 0, high: 200}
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
