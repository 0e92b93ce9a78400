# Gain search on the walking controller's own parameters (the lab's controller.* axes): lateral
# foot-placement gains and the swing-foot K_p over the hard commands, each robot 20 s, with sensor
# noise so that robots of one cell differ. GPU-sized (4 x 3 x 3 x 3 x 4 = 432 rollouts);
#   hzd sweep configs/walk_gains.yaml --out runs/walk_gains && hzd report runs/walk_gains
name: walk_gains
seed: 0
duration: 20.0
chunk_size: 432
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
grid:
  command.vx: [0.0, 0.5, 1.0, -0.5]
  command.vy: [-0.3, 0.0, 0.3]
  controller.fp_kd[y]: [0.15, 0.20, 0.25]
  controller.kp[swing_foot_pitch]: [25, 40, 50]
random:
  n: 4
  axes:
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
