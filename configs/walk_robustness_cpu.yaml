# A CPU-sized cut of walk_robustness.yaml: the same random axes and seed (every mismatch at once, rough
# heightfield), 12 draws x 2 speeds x 2 push forces = 48 rollouts of 10 s, about 5 min on 2 cores.
#   hzd sweep configs/walk_robustness_cpu.yaml --out runs/walk_robustness_cpu --resume && hzd report runs/walk_robustness_cpu
# Two controller settings on the same draws: copy this file, change the `controller` section (and the name),
# sweep both, then `hzd compare RUN_A RUN_B` (docs/results.md, "Robustness").
name: walk_robustness_cpu
seed: 2
duration: 10.0
chunk_size: 48
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
fixed:
  terrain.kind: rough
  terrain.wavelength: 0.5   # m, shortest bump wavelength
  push.time: 3.0            # s
  push.duration: 0.1        # s
grid:
  command.vx: [0.0, 0.6]                 # m/s
  command.vy: [0.0]                      # m/s
  push.force: [0, 75]                    # N (impulse 7.5 N s)
random:
  n: 12
  axes:
    push.direction: {dist: uniform, low: 0, high: 360}
    push.phase: {dist: uniform, low: 0.0, high: 0.9}
    plant.mass_scale: {dist: uniform, low: 0.85, high: 1.15}
    plant.inertia_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.spring_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.friction: {dist: uniform, low: 0.4, high: 1.2}
    plant.motor_scale: {dist: uniform, low: 0.8, high: 1.0}
    gains.kp_scale: {dist: uniform, low: 0.7, high: 1.3}
    gains.kd_scale: {dist: uniform, low: 0.7, high: 1.3}
    terrain.amplitude: {dist: choice, values: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]}   # m; 6 x 8 terrains, generated once each
    terrain.seed: {dist: randint, low: 0, high: 7}
    sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.002}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
    sensing.delay: {dist: randint, low: 0, high: 2}
