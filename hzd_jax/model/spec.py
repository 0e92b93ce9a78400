"""Names and index layout of the project's Cassie model (no MuJoCo, no JAX).

Coordinates follow the paper (Sec. II-A) and the MJCF's body order:

    qpos (23,) = [p_b (3) world position of the pelvis [m],
                  quat_b (4) pelvis orientation (w, x, y, z),
                  left leg (8) [rad], right leg (8) [rad]]
    qvel (22,) = [v_b (3) world linear velocity of the pelvis origin [m/s],
                  omega_b (3) pelvis angular velocity in the pelvis frame [rad/s],
                  left leg (8) [rad/s], right leg (8) [rad/s]]

with each leg ordered hip roll, hip yaw, hip pitch, knee, shin (knee spring),
tarsus, heel spring, foot. Indices are resolved here once; traced code never
looks up a name.
"""

from __future__ import annotations

SIDES = ("left", "right")
LEG_JOINTS = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "shin", "tarsus", "heel_spring", "foot")
ACTUATED_JOINTS = ("hip_roll", "hip_yaw", "hip_pitch", "knee", "foot")
SPRING_JOINTS = ("shin", "heel_spring")

NQ, NV, NU = 23, 22, 10
N_LEG = len(LEG_JOINTS)
QPOS_LEG0 = {"left": 7, "right": 7 + N_LEG}
QVEL_LEG0 = {"left": 6, "right": 6 + N_LEG}

JOINT_NAMES = tuple(f"{s}_{j}" for s in SIDES for j in LEG_JOINTS)
ACTUATOR_NAMES = tuple(f"{s}_{j}" for s in SIDES for j in ACTUATED_JOINTS)


def qpos_index(side: str, joint: str) -> int:
    return QPOS_LEG0[side] + LEG_JOINTS.index(joint)


def qvel_index(side: str, joint: str) -> int:
    return QVEL_LEG0[side] + LEG_JOINTS.index(joint)


#: qvel indices of the actuated joints, in actuator order (rows of B are these).
ACTUATED_QVEL = tuple(qvel_index(s, j) for s in SIDES for j in ACTUATED_JOINTS)
ACTUATED_QPOS = tuple(qpos_index(s, j) for s in SIDES for j in ACTUATED_JOINTS)
SPRING_QVEL = {s: tuple(qvel_index(s, j) for j in SPRING_JOINTS) for s in SIDES}
SPRING_QPOS = {s: tuple(qpos_index(s, j) for j in SPRING_JOINTS) for s in SIDES}

#: Sites the outputs and constraints use (per side).
SITE_KINDS = ("hip_pitch", "thigh_connector", "heel_spring_end", "foot_pitch", "sole", "toe", "heel")
SITES = tuple(f"{s}_{k}" for s in SIDES for k in SITE_KINDS) + ("pelvis",)

ACHILLES_LENGTH = 0.5012  # [m] paper eq. 5
FOOT_LENGTH = 0.14  # [m] heel to toe, paper eq. 4

#: Output names, in the order of the paper's gain vectors (CASSIE_FACTS.md:
#: the order of the authors' controller and library).
OUTPUT_NAMES = (
    "pelvis_roll",
    "pelvis_pitch",
    "stance_hip_yaw",
    "stance_leg_length",
    "swing_leg_length",
    "swing_leg_pitch",
    "swing_hip_roll",
    "swing_hip_yaw",
    "swing_foot_pitch",
)
N_OUTPUTS = len(OUTPUT_NAMES)


def other(side: str) -> str:
    return "right" if side == "left" else "left"
