# A CPU-sized cut of walk_envelope.yaml for comparing controller options (issue 25's targets): mass and
# motor strength 0.8-1.2 one at a time, 20 N s pushes, 6 cm bumps, 4 ms delay, friction 0.4, each alone at
# 2 speeds x 2 random draws (push direction and phase, terrain seed) = 56 rollouts of 10 s (~5 min on 2 cores).
#   hzd sweep configs/walk_envelope_cpu.yaml --out runs/walk_envelope_cpu --resume && hzd report runs/walk_envelope_cpu
# Compare two controller settings on the same draws with --params / controller.preset and `hzd compare`.
name: walk_envelope_cpu
seed: 2
duration: 10.0
chunk_size: 56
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
  command.vx: [0.0, 0.6]    # m/s
  command.vy: [0.0]         # m/s
factors:
  plant.mass_scale: [0.8, 0.9, 1.1, 1.2]
  plant.motor_scale: [0.8, 0.9, 1.1, 1.2]
  push.force: [100, 200]                  # N for 0.1 s (10, 20 N s)
  terrain.amplitude: [0.06]               # m, peak to peak
  sensing.delay: [4]                      # ms
  plant.friction: [0.4]
random:
  n: 2
  axes:
    push.direction: {dist: uniform, low: 0, high: 360}
    push.phase: {dist: uniform, low: 0.0, high: 0.9}
    terrain.seed: {dist: randint, low: 0, high: 7}
