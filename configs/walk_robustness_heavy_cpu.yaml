# Heavy plants with weak motors on a CPU: walk_robustness_cpu.yaml's axes and seed (every mismatch at once, rough
# heightfield) with mass x 1.1-1.2 and motors x 0.8-0.9, so that the plant needs 1.2-1.5 x the model's torque (the
# part of walk_robustness.yaml that falls most), 12 draws x 2 speeds x pushes 0 / 150 N = 48 rollouts of 10 s
# (~4 min on 2 cores).
#   hzd sweep configs/walk_robustness_heavy_cpu.yaml --out runs/heavy_NAME --params FILE && hzd compare RUN_A RUN_B
name: walk_robustness_heavy_cpu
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
  push.force: [0, 150]                   # N (impulse 15 N s)
random:
  n: 12
  axes:
    push.direction: {dist: uniform, low: 0, high: 360}
    push.phase: {dist: uniform, low: 0.0, high: 0.9}
    plant.mass_scale: {dist: uniform, low: 1.1, high: 1.2}
    plant.inertia_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.spring_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.friction: {dist: uniform, low: 0.4, high: 1.2}
    plant.motor_scale: {dist: uniform, low: 0.8, high: 0.9}
    gains.kp_scale: {dist: uniform, low: 0.7, high: 1.3}
    gains.kd_scale: {dist: uniform, low: 0.7, high: 1.3}
    terrain.amplitude: {dist: choice, values: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]}   # m; 6 x 8 terrains, generated once each
    terrain.seed: {dist: randint, low: 0, high: 7}
    sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.002}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
    sensing.delay: {dist: randint, low: 0, high: 2}
