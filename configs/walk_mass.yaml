# One factor at a time: the plant's mass mismatch alone (the controller keeps its nominal model), on flat
# ground, no push, no noise: 3 commanded speeds x 7 mass scales = 21 rollouts of 10 s (CPU-sized).
#   hzd sweep configs/walk_mass.yaml --out runs/walk_mass --resume && hzd report runs/walk_mass
# walk_robustness (GPU) found plant.mass_scale the dominant axis; this isolates it.
name: walk_mass
seed: 0
duration: 10.0
chunk_size: 21
record_hz: 50
controller:
  kind: walking
  library: gaits/cassie_library.npz
grid:
  command.vx: [-0.3, 0.3, 0.9]                               # m/s
  plant.mass_scale: [0.85, 0.90, 0.95, 1.0, 1.05, 1.10, 1.15]   # every body's mass
