# Push recovery at speed on a CPU: walk_push_cpu.yaml's 48 pushes per speed (150 N or 200 N on the pelvis for
# 0.1 s, 8 directions x 3 step phases, level ground) at 1.0 m/s forward, where the controller's foot placement
# blends in the reduced model (controller.fp_model_speed) = 48 rollouts of 8 s (~4 min on 2 cores).
#   hzd sweep configs/walk_push_fast_cpu.yaml --out runs/walk_push_fast_cpu --params FILE && hzd compare RUN1 RUN2
name: walk_push_fast_cpu
seed: 3
duration: 8.0
chunk_size: 48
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
  command.vx: [1.0]                                        # m/s
  command.vy: [0.0]                                        # m/s
  push.direction: [0, 45, 90, 135, 180, 225, 270, 315]     # deg, world frame (0 = +x, forward)
  push.phase: [0.1, 0.5, 0.85]                             # step phase at which the push starts
  push.force: [150, 200]                                   # N
