# A CPU-sized cut of configs/walk_robustness_holdout.yaml: the held-out judge of tuned parameters (the
# tuners' perturbation distribution, every mismatch at once both ways on flat ground, with a seed no tuning
# run uses), 15 speeds x 4 draws = 60 rollouts x 10 s, a few minutes on 2 cores:
#   hzd sweep configs/walk_robustness_holdout_cpu.yaml --out runs/holdout_cpu_paper
#   hzd sweep configs/walk_robustness_holdout_cpu.yaml --out runs/holdout_cpu_tuned --params runs/tune_robust_cpu/best_params.json
#   hzd compare runs/holdout_cpu_paper runs/holdout_cpu_tuned
name: walk_robustness_holdout_cpu
seed: 7
duration: 10.0
chunk_size: 60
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
  n: 4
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
