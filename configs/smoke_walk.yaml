# The main job (README): a CPU-sized walking robustness sweep (36 rollouts x 4 s, one compiled rollout).
#   hzd sweep configs/smoke_walk.yaml --out runs/smoke_walk --resume && hzd report runs/smoke_walk --json
# On a single gait instead of the library (a 1 x 1 library):
#   hzd sweep configs/smoke_walk.yaml --out runs/smoke_walk1 --library gaits/single/gait_vx+0.50_vy+0.00.npz
# The walking controller of the paper's Sec. IV starts every robot from the initial state of the
# library gait nearest to its command (left stance, tau = 0) and follows the commanded speed
# (3 x 3 grid inside the library's box) while it is pushed sideways once (4 forces, 0.1 s,
# the first control step at t >= 1.5 s with gait phase >= 0.25).
name: smoke_walk
seed: 0
duration: 4.0          # simulated seconds per rollout
chunk_size: 36         # rollouts per batched call: the whole sweep in one call
record_hz: 50          # stored trajectories of the worst / median / best rollouts
controller:
  kind: walking
  library: gaits/cassie_library.npz   # relative to the repository root; `hzd sweep --library PATH` overrides it
  # kp / kd: 9 output gains each (hzd_jax.model.spec.OUTPUT_NAMES order); default: the paper's eq. 21 gains
fixed:
  push.time: 1.5       # s
  push.phase: 0.25     # -
  push.duration: 0.1   # s
  push.direction: 90   # deg (+y, to the left)
grid:
  command.vx: [0.0, 0.3, 0.6]          # m/s
  command.vy: [-0.2, 0.0, 0.2]         # m/s
  push.force: [0, 40, 80, 120]         # N (impulses 0 .. 12 N s)
