# configs/walk_envelope.yaml with K_p x 1.5 and K_d x 2 together (docs/results.md, "Robustness": the pair on the
# CPU cut of walk_robustness): the same 3078 samples as the other envelope configs.
#   hzd sweep configs/walk_envelope_kp15_kd2.yaml --out runs/walk_envelope_kp15_kd2 --resume && hzd report runs/walk_envelope_kp15_kd2
name: walk_envelope_kp15_kd2
seed: 2
duration: 10.0
chunk_size: 1026       # 3 chunks; a device-memory knob (results do not depend on it)
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
  kp: [1350, 750, 450, 375, 300, 300, 300, 300, 37.5]   # the paper K_p x 1.5
  kd: [24, 12, 8, 12, 10, 12, 8, 8, 4]                  # the paper K_d x 2
fixed:
  terrain.kind: rough
  terrain.wavelength: 0.5   # m, shortest bump wavelength
  push.time: 3.0            # s
  push.duration: 0.1        # s
grid:
  command.vx: [-0.6, -0.3, 0.0, 0.3, 0.6, 0.9]   # m/s
  command.vy: [-0.3, 0.0, 0.3]                   # m/s
factors:
  plant.mass_scale: [0.8, 0.85, 0.9, 0.95, 1.05, 1.1, 1.15, 1.2]     # every body's mass (and inertia) x this
  plant.motor_scale: [0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.1, 1.2]     # torque per unit of motor command
  plant.inertia_scale: [0.6, 0.8, 1.2, 1.4]
  plant.spring_scale: [0.6, 0.8, 1.2, 1.4]                           # knee and heel spring stiffness
  plant.friction: [0.3, 0.4, 0.6, 0.8]                               # foot-ground friction coefficient
  plant.damping_scale: [0.0, 0.5, 2.0, 4.0]                          # joint damping
  push.force: [50, 100, 150, 200, 250, 300]                          # N, for 0.1 s (5 .. 30 N s)
  terrain.amplitude: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]            # m, peak to peak
  sensing.delay: [1, 2, 3, 4]                                        # control steps (ms)
  sensing.qvel_noise: [0.05, 0.1, 0.2, 0.4]                          # rad/s or m/s, std
  gains.kp_scale: [0.5, 0.7, 1.3, 1.6]                               # all output K_p
random:
  n: 3
  axes:
    push.direction: {dist: uniform, low: 0, high: 360}
    push.phase: {dist: uniform, low: 0.0, high: 0.9}
    terrain.seed: {dist: randint, low: 0, high: 7}
