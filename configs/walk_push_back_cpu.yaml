# Pushes from behind (issue 25): walk_push_cpu.yaml's pushes with a backward component only, 135/180/225 deg x
# 3 step phases x 150/200 N x vx 0 and 0.6 m/s = 36 rollouts of 8 s, same seed and fixed keys.
#   hzd sweep configs/walk_push_back_cpu.yaml --out runs/push_back --params FILE && hzd compare runs/A runs/B
name: walk_push_back_cpu
seed: 3
duration: 8.0
chunk_size: 36
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
fixed:
  terrain.kind: rough       # the envelope's heightfield scene, level (as walk_push_cpu.yaml)
  terrain.amplitude: 0.0
  push.time: 3.0            # s; the push starts at the first control step at or after this with the phase below
  push.duration: 0.1        # s
grid:
  command.vx: [0.0, 0.6]                                   # m/s
  command.vy: [0.0]                                        # m/s
  push.direction: [135, 180, 225]                          # deg, world frame (0 = +x, forward)
  push.phase: [0.1, 0.5, 0.85]                             # step phase at which the push starts
  push.force: [150, 200]                                   # N
