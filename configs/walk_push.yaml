# Push recovery, GPU-sized (issue 25's push target: 200 N for 0.1 s in any direction at any phase): a 100, 150
# or 200 N push on the pelvis for 0.1 s (10-20 N s), 16 horizontal directions x 6 step phases, at 6 forward
# speeds, on level ground = 1728 rollouts of 8 s. The CPU cut is configs/walk_push_cpu.yaml.
#   hzd sweep configs/walk_push.yaml --out runs/walk_push --resume && hzd report runs/walk_push
name: walk_push
seed: 3
duration: 8.0
chunk_size: 1728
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
  command.vx: [-0.6, -0.3, 0.0, 0.3, 0.6, 0.9]                                          # m/s
  command.vy: [0.0]                                                                     # m/s
  push.direction: [0, 22.5, 45, 67.5, 90, 112.5, 135, 157.5, 180, 202.5, 225, 247.5, 270, 292.5, 315, 337.5]  # deg, world frame (0 = +x)
  push.phase: [0.05, 0.2, 0.35, 0.5, 0.65, 0.8]                                         # step phase at which the push starts
  push.force: [100, 150, 200]                                                           # N
