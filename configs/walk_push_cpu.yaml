# Push recovery on a CPU (issue 25's push target): a 150 N or 200 N push on the pelvis for 0.1 s (15, 20 N s),
# 8 horizontal directions x 3 step phases, at 2 speeds, on level ground = 96 rollouts of 8 s (~7 min on 2
# cores). Compare foot-placement options on the same pushes with --params and `hzd compare`.
#   hzd sweep configs/walk_push_cpu.yaml --out runs/walk_push_cpu --resume && hzd report runs/walk_push_cpu
name: walk_push_cpu
seed: 3
duration: 8.0
chunk_size: 96
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
fixed:
  terrain.kind: rough       # the envelope's heightfield scene, level (one compiled rollout with walk_envelope*)
  terrain.amplitude: 0.0
  push.time: 3.0            # s; the push starts at the first control step at or after this with the phase below
  push.duration: 0.1        # s
grid:
  command.vx: [0.0, 0.6]                                   # m/s
  command.vy: [0.0]                                        # m/s
  push.direction: [0, 45, 90, 135, 180, 225, 270, 315]     # deg, world frame (0 = +x, forward)
  push.phase: [0.1, 0.5, 0.85]                             # step phase at which the push starts
  push.force: [150, 200]                                   # N
