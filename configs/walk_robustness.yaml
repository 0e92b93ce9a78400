# A GPU-sized walking robustness sweep: 7 x 5 commanded speeds over the whole library box
# x 3 push forces x 32 random draws (push direction and phase, mass / inertia / spring / friction /
# motor mismatch, gain scales, terrain roughness, sensor noise and delay) = 3360 rollouts of 10 s.
#   hzd sweep configs/walk_robustness.yaml --out runs/walk_robustness --resume && hzd report runs/walk_robustness
# All rollouts run on the heightfield scene (one compiled rollout): terrain.amplitude = 0 is level
# ground, up to 5 cm peak to peak elsewhere (level within 1 m of the start). NOTE: the heightfield
# spans x, y in [-10, 10] m, so a robot walking faster than about 1 m/s reaches its edge (and falls
# off it) before 10 s; results at vx = 1.2 m/s late in the run measure the scene, not the controller.
name: walk_robustness
seed: 2
duration: 10.0
chunk_size: 1120       # 3 chunks; a device-memory knob (results do not depend on it)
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
  command.vx: [-0.6, -0.3, 0.0, 0.3, 0.6, 0.9, 1.2]   # m/s: the library's vx range
  command.vy: [-0.4, -0.2, 0.0, 0.2, 0.4]             # m/s: the library's vy range
  push.force: [0, 75, 150]                           # N (impulses 0 .. 15 N s)
random:
  n: 32
  axes:
    push.direction: {dist: uniform, low: 0, high: 360}
    push.phase: {dist: uniform, low: 0.0, high: 0.9}
    plant.mass_scale: {dist: uniform, low: 0.85, high: 1.15}
    plant.inertia_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.spring_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.friction: {dist: uniform, low: 0.4, high: 1.2}
    plant.motor_scale: {dist: uniform, low: 0.8, high: 1.0}
    gains.kp_scale: {dist: uniform, low: 0.7, high: 1.3}
    gains.kd_scale: {dist: uniform, low: 0.7, high: 1.3}
    terrain.amplitude: {dist: choice, values: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]}   # m; 6 x 8 terrains, generated once each
    terrain.seed: {dist: randint, low: 0, high: 7}
    sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.002}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.05}
    sensing.delay: {dist: randint, low: 0, high: 2}
