# The end-to-end sweep benchmark (benchmarks/sweep_e2e.py): 4096 walking rollouts x 10 s on the
# heightfield scene with every random axis (random joystick schedules for the commands), recording on.
#   python3 -m benchmarks.sweep_e2e                         # GPU size
#   python3 -m benchmarks.sweep_e2e --robots 32 --seconds 0.5   # CPU size
name: bench_e2e
seed: 22
duration: 10.0
chunk_size: auto
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
fixed:
  terrain.kind: rough
joystick: {hold: 2.0, vx: [-0.3, 0.6], vy: [-0.2, 0.2]}   # m/s: inside the library's box
random:
  n: 4096
  axes:
    push.force: {dist: uniform, low: 0, high: 150}        # N
    push.direction: {dist: uniform, low: 0, high: 360}    # deg
    push.time: {dist: uniform, low: 1.0, high: 8.0}       # s
    push.phase: {dist: uniform, low: 0.0, high: 0.9}
    push.duration: {dist: uniform, low: 0.05, high: 0.2}  # s
    plant.mass_scale: {dist: uniform, low: 0.85, high: 1.15}
    plant.inertia_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.spring_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.damping_scale: {dist: uniform, low: 0.5, high: 2.0}
    plant.friction: {dist: uniform, low: 0.4, high: 1.2}
    plant.motor_scale: {dist: uniform, low: 0.8, high: 1.0}
    gains.kp_scale: {dist: uniform, low: 0.7, high: 1.3}
    gains.kd_scale: {dist: uniform, low: 0.7, high: 1.3}
    terrain.amplitude: {dist: choice, values: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]}   # m
    terrain.wavelength: {dist: choice, values: [0.5, 1.0, 2.0]}                      # m
    terrain.seed: {dist: randint, low: 0, high: 7}
    sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.002}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
    sensing.delay: {dist: randint, low: 0, high: 2}
