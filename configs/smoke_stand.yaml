# A CPU-sized standing robustness sweep (64 rollouts x 3 s).
# The robot stands under the joint PD hold of hzd_jax.sim.stand and is pushed on the
# pelvis (4 forces x 4 directions, 0.1 s at t = 1 s) while its plant differs from the
# controller's model (4 seeded random draws of mass, springs, friction, motor strength)
# and its measurements are noisy and delayed.
name: smoke_stand
seed: 0
duration: 3.0          # simulated seconds per rollout
chunk_size: 32         # rollouts per batched call
record_hz: 50          # stored trajectories of the worst / median / best rollouts
controller:
  kind: stand
fixed:
  push.time: 1.0       # s
  push.duration: 0.1   # s
grid:
  push.force: [0, 40, 80, 120]          # N (impulses 0 .. 12 N s)
  push.direction: [0, 90, 180, 270]     # deg, 0 = forward
random:
  n: 4
  axes:
    plant.mass_scale: {dist: uniform, low: 0.85, high: 1.15}
    plant.spring_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.friction: {dist: uniform, low: 0.4, high: 1.2}
    plant.motor_scale: {dist: uniform, low: 0.8, high: 1.0}
    sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.002}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
    sensing.delay: {dist: randint, low: 0, high: 3}
