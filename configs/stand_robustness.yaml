# A larger standing robustness sweep (GPU-sized: 4 terrains x 6 push forces x 8 directions x 32
# random plants = 6144 rollouts of 4 s). Terrain kinds share compiled rollouts by scene
# structure: flat and slope ('plane'), step, rough.
name: stand_robustness
seed: 1
duration: 4.0
chunk_size: 1024
record_hz: 50
controller:
  kind: stand
fixed:
  push.time: 1.5
  push.duration: 0.1
  terrain.slope: 5.0          # deg (used where terrain.kind = slope)
  terrain.step_height: -0.05  # m   (used where terrain.kind = step: the robot stands 0.5 m from a 5 cm drop)
  terrain.amplitude: 0.05     # m   (used where terrain.kind = rough)
  terrain.wavelength: 0.5
grid:
  terrain.kind: [flat, slope, step, rough]
  push.force: [0, 25, 50, 75, 100, 150]
  push.direction: [0, 45, 90, 135, 180, 225, 270, 315]
random:
  n: 32
  axes:
    plant.mass_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.inertia_scale: {dist: uniform, low: 0.8, high: 1.2}
    plant.spring_scale: {dist: uniform, low: 0.7, high: 1.3}
    plant.friction: {dist: uniform, low: 0.3, high: 1.2}
    plant.motor_scale: {dist: uniform, low: 0.7, high: 1.0}
    plant.damping_scale: {dist: uniform, low: 0.5, high: 2.0}
    gains.kp_scale: {dist: uniform, low: 0.5, high: 1.5}
    gains.kd_scale: {dist: uniform, low: 0.5, high: 1.5}
    sensing.qpos_noise: {dist: uniform, low: 0.0, high: 0.005}
    sensing.qvel_noise: {dist: uniform, low: 0.0, high: 0.1}
    sensing.delay: {dist: randint, low: 0, high: 5}
