"""Build the project's MJCF of Cassie from the paper's URDF (offline, run once).

`hzd model build --urdf PATH` reads the paper's 22-DOF URDF (Reher & Ames,
cassie_description/cassie_v4.urdf), adds what the URDF does not carry (free
joint, springs, achilles rods, motors, foot contacts, a standing keyframe) from
the numbers below, and writes `models/cassie.xml`. The project never reads the
URDF at run time: the generated MJCF is committed and is the model.

Every number added here cites its source (see models/README.md for the table).
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

# --------------------------------------------------------------------------
# Facts the URDF does not carry. Sources: CASSIE_FACTS.md (collected from the
# paper, cassie_description's FROST model file and Agility's documentation).
# --------------------------------------------------------------------------

#: URDF joint name suffix -> project joint name suffix, in the paper's per-leg
#: coordinate order (hip roll, hip yaw, hip pitch, knee, shin, tarsus, heel
#: spring, foot).
JOINTS = (
    ("HipRoll", "hip_roll"),
    ("HipYaw", "hip_yaw"),
    ("HipPitch", "hip_pitch"),
    ("KneePitch", "knee"),
    ("ShinPitch", "shin"),
    ("TarsusPitch", "tarsus"),
    ("AchillesSpring", "heel_spring"),
    ("FootPitch", "foot"),
)

#: Gear ratios, motor to joint (CASSIE_FACTS: hip roll 25, hip yaw 25, hip pitch 16, knee 16, foot 50).
GEAR = {"hip_roll": 25.0, "hip_yaw": 25.0, "hip_pitch": 16.0, "knee": 16.0, "foot": 50.0}
ACTUATED = tuple(GEAR)

#: Spring stiffness [N m/rad] and damping [N m s/rad] (paper Sec. II-A; CASSIE_FACTS).
SPRINGS = {"shin": (2300.0, 4.6), "heel_spring": (2000.0, 4.0)}

#: Achilles rod: thigh connector in the hip-pitch frame (z = +0.045 left, -0.045
#: right), heel-spring end in the heel-spring frame, rod length (paper eq. 5).
ACHILLES_THIGH = {"left": (0.0, 0.0, 0.045), "right": (0.0, 0.0, -0.045)}
ACHILLES_HEEL = (0.11877, -0.01, 0.0)
ACHILLES_LENGTH = 0.5012

#: Sole frame origin in the foot-pitch frame; toe and heel at +-FOOT_HALF_LENGTH
#: along the sole x axis (foot length l = 0.14 m, paper eq. 4).
SOLE_OFFSET = {"left": (0.01762, 0.05219, 0.0), "right": (0.01762, 0.05219, 0.0)}
FOOT_HALF_LENGTH = 0.07
#: Direction of the foot's toe-heel line in the foot-pitch frame: -40 deg from
#: the frame's x axis, from Agility's foot collision capsule (agility_cassie/
#: cassie.xml: fromto -0.052821 0.092622 0 -> 0.069746 -0.010224 0), which runs
#: from toe to heel (checked: with the foot flat and the pelvis facing +x, this
#: end lies behind). The sole normal (up, out of the ground) is this rotated by -90 deg
#: in the foot plane, i.e. pointing from the sole to the foot's centre line.
FOOT_LINE_ANGLE = math.atan2(-0.010224 - 0.092622, 0.069746 + 0.052821)
#: Radius of the toe and heel contact spheres; their centres sit this far above
#: the sole points along the sole normal, so the contact points are the sole points.
CONTACT_RADIUS = 0.01

#: Simulation options: 2 kHz physics (control at 1 kHz, two physics steps per
#: control step), Newton solver with 4 iterations and 8 line-search steps
#: (docs/pitfalls.md: 4/8 was NaN-free on perturbed rollouts, 1/4 was not), Euler
#: integration (joint damping is integrated implicitly by MuJoCo's Euler).
TIMESTEP = 0.0005
SOLVER_ITERATIONS = 4
LS_ITERATIONS = 8
#: Equality solref time constant: 2 x timestep, the stiffest MuJoCo allows, so
#: the achilles rod stretches < 1 mm under standing and walking loads.
EQ_SOLREF = (2 * TIMESTEP, 1.0)
EQ_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
FRICTION = 1.0
#: foot-ground contact softness: time constant 10 x timestep. MuJoCo's default (0.02 s) let the
#: stance foot sink 4-8 mm under walking loads (measured), which the rigid-contact gait plans do
#: not have; 0.005 s cuts that by (0.02 / 0.005)^2 = 16x. The floor geoms of models/scene_*.xml
#: carry the same value (MuJoCo mixes the pair's solref).
CONTACT_SOLREF = (10 * TIMESTEP, 1.0)


@dataclasses.dataclass(frozen=True)
class UrdfLink:
    name: str
    mass: float
    com: tuple
    inertia: tuple  # ixx iyy izz ixy ixz iyz


@dataclasses.dataclass(frozen=True)
class UrdfJoint:
    name: str
    parent: str
    child: str
    xyz: tuple
    rpy: tuple
    axis: tuple
    lower: float
    upper: float
    effort: float
    velocity: float


def _floats(s: str) -> tuple:
    return tuple(float(v) for v in s.split())


def parse_urdf(path: Path) -> tuple[dict, list, dict]:
    """Links, joints and rotor inertias (motor side) of the URDF."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise ValueError(f"{path}: cannot read URDF: {e}") from e
    links = {}
    for ln in root.findall("link"):
        inert = ln.find("inertial")
        o = inert.find("origin")
        i = inert.find("inertia").attrib
        if o is not None and any(abs(v) > 0 for v in _floats(o.get("rpy", "0 0 0"))):
            raise ValueError(f"{path}: link {ln.get('name')}: rotated inertial frames are not handled")
        links[ln.get("name")] = UrdfLink(
            name=ln.get("name"),
            mass=float(inert.find("mass").get("value")),
            com=_floats(o.get("xyz")),
            inertia=tuple(float(i[k]) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")),
        )
    joints = []
    for j in root.findall("joint"):
        o, lim = j.find("origin"), j.find("limit")
        joints.append(
            UrdfJoint(
                name=j.get("name"),
                parent=j.find("parent").get("link"),
                child=j.find("child").get("link"),
                xyz=_floats(o.get("xyz")),
                rpy=_floats(o.get("rpy")),
                axis=_floats(j.find("axis").get("xyz")),
                lower=float(lim.get("lower")),
                upper=float(lim.get("upper")),
                effort=float(lim.get("effort")),
                velocity=float(lim.get("velocity")),
            )
        )
    rotor = {}
    for t in root.findall("transmission"):
        mi = t.find("actuator/motorInertia")
        if mi is not None:
            rotor[t.find("joint").get("name")] = float(mi.text)
    return links, joints, rotor


def rpy_to_quat(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw (R = Rz(y) Ry(p) Rx(r)) as a (w, x, y, z) quaternion."""
    r, p, y = rpy
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def _fmt(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)


def sole_frame(side: str) -> tuple[np.ndarray, np.ndarray]:
    """Sole frame in the foot-pitch frame: origin and rotation matrix (columns x, y, z).

    x points from heel to toe along the foot line, z is the sole normal (up when
    the foot is flat), y = z cross x.
    """
    a = FOOT_LINE_ANGLE
    # Agility's capsule runs toe -> heel; the sole x axis points to the toe.
    x = -np.array([math.cos(a), math.sin(a), 0.0])
    z = np.array([-math.sin(a), math.cos(a), 0.0])  # normal of the foot line in the foot plane
    # The sole points sit below the foot's centre line: the normal must point
    # from the sole origin towards the capsule's centre line.
    centre = np.array([(-0.052821 + 0.069746) / 2, (0.092622 - 0.010224) / 2, 0.0])
    if np.dot(centre - np.array(SOLE_OFFSET[side]), z) < 0:
        z = -z
    y = np.cross(z, x)
    return np.array(SOLE_OFFSET[side]), np.stack([x, y, z], axis=1)


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    import mujoco

    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return q


def symmetric_pelvis(ln) -> tuple[tuple, tuple]:
    """The pelvis inertial made mirror-symmetric about its x-z plane: CoM y = 0, Ixy = Iyz = 0.

    The URDF's pelvis has CoM y = 0.346 mm and Ixy = 1.69e-4, Iyz = 5.16e-4 kg m^2 (the legs are
    exact mirror images). The gait library relies on the left/right relabeling (vy = 0 gaits solve
    one domain, vy < 0 gaits are mirror images of vy > 0 ones); with the asymmetric pelvis the
    mirrored domain missed MuJoCo's inverse dynamics by up to 1.5e-3 of the hip-pitch limit (0.3 N
    on the base's vertical row, measured on the (0, 0) gait), beyond the 1e-3 the issue asks.
    """
    ixx, iyy, izz, _ixy, ixz, _iyz = ln.inertia
    return (ln.com[0], 0.0, ln.com[2]), (ixx, iyy, izz, 0.0, ixz, 0.0)


def build_xml(urdf_path: Path, keyframe_qpos: np.ndarray | None = None,
              keyframe_ctrl: np.ndarray | None = None, polycoef: dict | None = None) -> str:
    """MJCF text of the robot (no scene)."""
    links, joints, rotor = parse_urdf(urdf_path)
    by_parent: dict[str, list[UrdfJoint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    name_map = {}
    for side, Side in (("left", "Left"), ("right", "Right")):
        for uj, pj in JOINTS:
            name_map[Side + uj] = (side, pj)
    missing = [k for k in name_map if k not in {j.name for j in joints}]
    if missing:
        raise ValueError(f"{urdf_path}: joints missing from the URDF: {missing}")

    mj = ET.Element("mujoco", model="cassie_hzd")
    ET.SubElement(mj, "compiler", angle="radian", autolimits="true", inertiafromgeom="false")
    ET.SubElement(
        mj, "option", timestep=f"{TIMESTEP}", iterations=str(SOLVER_ITERATIONS),
        ls_iterations=str(LS_ITERATIONS), solver="Newton", integrator="Euler", cone="pyramidal",
    )
    default = ET.SubElement(mj, "default")
    dcls = ET.SubElement(default, "default", {"class": "cassie"})
    ET.SubElement(dcls, "geom", contype="0", conaffinity="0", group="1", rgba="0.85 0.45 0.15 1")
    ET.SubElement(dcls, "site", group="4", size="0.005")
    dfoot = ET.SubElement(dcls, "default", {"class": "foot_contact"})
    ET.SubElement(dfoot, "geom", type="sphere", size=f"{CONTACT_RADIUS}", contype="1", conaffinity="0",
                  condim="3", friction=f"{FRICTION} 0.005 0.0001", solref=_fmt(CONTACT_SOLREF), group="3",
                  rgba="0.2 0.2 0.2 1")
    ET.SubElement(default, "equality", solref=_fmt(EQ_SOLREF), solimp=_fmt(EQ_SOLIMP))

    world = ET.SubElement(mj, "worldbody")

    def add_body(parent_el, link_name: str, joint: UrdfJoint | None):
        ln = links[link_name]
        attrs = {"name": link_name}
        if joint is None:
            attrs["pos"] = "0 0 1.0"
            attrs["childclass"] = "cassie"
        else:
            attrs["pos"] = _fmt(joint.xyz)
            attrs["quat"] = _fmt(rpy_to_quat(joint.rpy))
        b = ET.SubElement(parent_el, "body", attrs)
        com, inertia = (symmetric_pelvis(ln) if joint is None else (ln.com, ln.inertia))
        ET.SubElement(b, "inertial", pos=_fmt(com), mass=f"{ln.mass:.12g}", fullinertia=_fmt(inertia))
        if joint is None:
            ET.SubElement(b, "freejoint", name="floating_base")
            ET.SubElement(b, "geom", type="box", size="0.08 0.12 0.06", pos="0.05 0 0.03", mass="0")
            ET.SubElement(b, "site", name="pelvis", pos="0 0 0")
        else:
            side, pj = name_map[joint.name]
            jattrs = {"name": f"{side}_{pj}", "axis": _fmt(joint.axis), "range": _fmt((joint.lower, joint.upper))}
            if pj in SPRINGS:
                k, d = SPRINGS[pj]
                jattrs.update(stiffness=f"{k:g}", damping=f"{d:g}", springref="0")
            if pj in GEAR:
                jattrs["armature"] = f"{rotor[joint.name] * GEAR[pj] ** 2:.12g}"
            ET.SubElement(b, "joint", jattrs)
            # visual: a capsule from this joint to each child joint (no collision, no mass)
            for cj in by_parent.get(link_name, []):
                if np.linalg.norm(cj.xyz) > 1e-3:
                    ET.SubElement(b, "geom", type="capsule", size="0.018", fromto="0 0 0 " + _fmt(cj.xyz), mass="0")
            if pj == "hip_pitch":
                ET.SubElement(b, "site", name=f"{side}_thigh_connector", pos=_fmt(ACHILLES_THIGH[side]))
                ET.SubElement(b, "site", name=f"{side}_hip_pitch", pos="0 0 0")
            if pj == "heel_spring":
                ET.SubElement(b, "site", name=f"{side}_heel_spring_end", pos=_fmt(ACHILLES_HEEL))
                ET.SubElement(b, "geom", type="capsule", size="0.01", fromto="0 0 0 " + _fmt(ACHILLES_HEEL), mass="0")
            if pj == "foot":
                o, R = sole_frame(side)
                ET.SubElement(b, "site", name=f"{side}_foot_pitch", pos="0 0 0")
                ET.SubElement(b, "site", name=f"{side}_sole", pos=_fmt(o), quat=_fmt(mat_to_quat(R)))
                for tag, s in (("toe", 1.0), ("heel", -1.0)):
                    p = o + s * FOOT_HALF_LENGTH * R[:, 0]
                    ET.SubElement(b, "site", name=f"{side}_{tag}", pos=_fmt(p))
                    ET.SubElement(b, "geom", {"name": f"{side}_{tag}", "class": "foot_contact",
                                              "pos": _fmt(p + CONTACT_RADIUS * R[:, 2]), "mass": "0"})
                ET.SubElement(b, "geom", type="capsule", size="0.012", mass="0",
                              fromto=_fmt(o - FOOT_HALF_LENGTH * R[:, 0] + 0.012 * R[:, 2]) + " "
                              + _fmt(o + FOOT_HALF_LENGTH * R[:, 0] + 0.012 * R[:, 2]))
        # children in URDF order; under the tarsus the heel spring comes before the foot,
        # which gives the paper's per-leg coordinate order
        for cj in sorted(by_parent.get(link_name, []), key=lambda j: [p for _, p in JOINTS].index(name_map[j.name][1])):
            add_body(b, cj.child, cj)

    roots = set(links) - {j.child for j in joints}
    if roots != {"pelvis"}:
        raise ValueError(f"{urdf_path}: expected one root link 'pelvis', found {sorted(roots)}")
    add_body(world, "pelvis", None)

    tendon = ET.SubElement(mj, "tendon")
    eq = ET.SubElement(mj, "equality")
    for side in ("left", "right"):
        sp = ET.SubElement(tendon, "spatial", name=f"{side}_achilles", width="0.006", rgba="0.3 0.3 0.8 1")
        ET.SubElement(sp, "site", site=f"{side}_thigh_connector")
        ET.SubElement(sp, "site", site=f"{side}_heel_spring_end")
        pc = (polycoef or {}).get(side, 0.0)
        ET.SubElement(eq, "tendon", name=f"{side}_achilles", tendon1=f"{side}_achilles", polycoef=_fmt((pc, 0, 0, 0, 0)))

    act = ET.SubElement(mj, "actuator")
    effort = {name_map[j.name]: j.effort for j in joints}
    for side in ("left", "right"):
        for pj in ACTUATED:
            e = effort[(side, pj)]
            ET.SubElement(act, "motor", name=f"{side}_{pj}", joint=f"{side}_{pj}", gear=f"{GEAR[pj]:g}",
                          ctrlrange=_fmt((-e, e)))

    if keyframe_qpos is not None:
        kf = ET.SubElement(mj, "keyframe")
        ET.SubElement(kf, "key", name="stand", qpos=_fmt(keyframe_qpos), ctrl=_fmt(keyframe_ctrl))
    ET.indent(mj)
    header = ("<!-- Generated by `hzd model build` (hzd_jax/model/build.py) from the paper's URDF\n"
              "     (Reher & Ames, cassie_description/cassie_v4.urdf, MIT). Do not edit by hand:\n"
              "     change build.py and regenerate. Sources of every number: models/README.md. -->\n")
    return header + ET.tostring(mj, encoding="unicode") + "\n"


# --------------------------------------------------------------------------
# The standing keyframe
# --------------------------------------------------------------------------

#: Knee angle of the standing pose [rad] (sets the standing height).
STAND_KNEE = -1.30
#: Hip roll of the standing pose, left leg (the right is mirrored) [rad]: a wide
#: stance. With the legs vertical (0) the feet are 0.26 m apart and the passive
#: springs make the legs too soft for a joint PD hold to keep the pelvis from
#: rolling over (measured: an unstable roll mode, growth 4.5 %/20 ms).
STAND_HIP_ROLL = 0.10


def standing_equilibrium(m, knee: float = STAND_KNEE, hip_roll: float = STAND_HIP_ROLL) -> tuple[np.ndarray, np.ndarray]:
    """Static equilibrium of the robot standing on flat feet: (qpos, motor ctrl).

    Unknowns: the 16 leg joints, the pelvis height, the 10 motor torques, the
    12 toe/heel contact forces and the 2 achilles rod forces. Equations:
    D qdd = 0, i.e. gravity + spring torques = B u + J_c^T f + J_ach^T lambda;
    toe and heel of both feet at z = 0; achilles rods at 0.5012 m; hip roll =
    +-hip_roll (wide stance), hip yaw = 0; knee = `knee`; toe and heel carry equal normal force (the feet
    are centred under the CoM). Tangential contact forces are regularised to
    zero (the internal force between the feet is statically indeterminate).
    The pelvis is level at x = y = 0.
    """
    import mujoco
    from scipy.optimize import least_squares

    from . import spec
    from .mjutil import tendon_jacobian

    d = mujoco.MjData(m)
    legq = [spec.qpos_index(s, j) for s in spec.SIDES for j in spec.LEG_JOINTS]
    pts = [m.site(f"{s}_{k}").id for s in spec.SIDES for k in ("toe", "heel")]
    tids = [m.tendon(f"{s}_achilles").id for s in spec.SIDES]
    gear = m.actuator_gear[:, 0]
    B = np.zeros((m.nv, m.nu))
    B[list(spec.ACTUATED_QVEL), range(m.nu)] = gear
    jacp = np.zeros((3, m.nv))

    def unpack(x):
        q = m.qpos0.copy()
        q[legq] = x[:16]
        q[2] = x[16]
        return q, x[17:27], x[27:39].reshape(4, 3), x[39:41]

    def residual(x):
        q, u, f, lam = unpack(x)
        d.qpos[:] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        gen = B @ u
        zs = []
        for i, sid in enumerate(pts):
            mujoco.mj_jacSite(m, d, jacp, None, sid)
            gen = gen + jacp.T @ f[i]
            zs.append(d.site_xpos[sid][2])
        ten = []
        Jt = tendon_jacobian(m, d)
        for k, tid in enumerate(tids):
            gen = gen + Jt[tid] * lam[k]
            ten.append(d.ten_length[tid] - ACHILLES_LENGTH)
        eq = (d.qfrc_bias - d.qfrc_passive - gen) / 10.0
        pose = [q[spec.qpos_index("left", "hip_roll")] - hip_roll, q[spec.qpos_index("right", "hip_roll")] + hip_roll]
        pose += [q[spec.qpos_index(s, "hip_yaw")] for s in spec.SIDES]
        pose += [q[spec.qpos_index(s, "knee")] - knee for s in spec.SIDES]
        bal = [(f[0, 2] - f[1, 2]) / 100.0, (f[2, 2] - f[3, 2]) / 100.0]
        reg = list(1e-2 * f[:, :2].reshape(-1) / 100.0)
        return np.concatenate([eq, 10 * np.array(zs), 10 * np.array(ten), pose, bal, reg])

    x0 = np.zeros(41)
    x0[:16] = [hip_roll, 0, 0.56, knee, 0, 1.53, 0, -1.62, -hip_roll, 0, 0.56, knee, 0, 1.53, 0, -1.62]
    x0[16] = 0.95
    x0[27:39].reshape(4, 3)[:, 2] = 85.0
    lo, hi = np.full(41, -np.inf), np.full(41, np.inf)
    lo[:16], hi[:16] = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    lo[27:39].reshape(4, 3)[:, 2] = 0.0  # unilateral normal forces
    sol = least_squares(residual, x0, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    r = residual(sol.x)
    if np.abs(r[:-8]).max() > 1e-6:
        raise RuntimeError(f"standing equilibrium not found: max residual {np.abs(r[:-8]).max():.2e}")
    q, u, f, _ = unpack(sol.x)
    return q, u  # u is already motor-side (B carries the gear ratios)


def settle(m, qpos: np.ndarray, ctrl: np.ndarray, seconds: float = 8.0) -> np.ndarray:
    """Simulate the held robot (MuJoCo C: ctrl + joint PD to qpos) until at rest; return its qpos.

    The equilibrium assumes rigid contacts and rods; this lets MuJoCo's soft
    contacts and equality settle (sub-millimetre) so the keyframe is at rest in simulation.
    """
    import mujoco

    from .hold import pd_hold_ctrl

    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    n_sub = int(round(0.001 / m.opt.timestep))
    for _ in range(int(seconds / 0.001)):
        d.ctrl[:] = pd_hold_ctrl(m, d.qpos, d.qvel, qpos, np, ctrl)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
    if np.abs(d.qvel).max() > 1e-3:
        raise RuntimeError(f"standing pose did not settle: |qvel|max = {np.abs(d.qvel).max():.2e}")
    return d.qpos.copy()


def write_model(urdf_path: Path, out_dir: Path) -> dict:
    """Generate cassie.xml (with achilles polycoef and standing keyframe) into out_dir."""
    import mujoco

    from .assets import load_mjcf

    out_dir = Path(out_dir)
    xml = build_xml(urdf_path)
    m0 = mujoco.MjModel.from_xml_string(xml)
    # tendon equality holds L - L(qpos0) = polycoef[0]: choose it so L = 0.5012 m
    L0 = {s: float(m0.tendon_length0[m0.tendon(f"{s}_achilles").id]) for s in ("left", "right")}
    polycoef = {s: ACHILLES_LENGTH - L0[s] for s in L0}
    xml = build_xml(urdf_path, polycoef=polycoef)
    tmp_robot, tmp_scene = out_dir / ".cassie.tmp.xml", out_dir / ".scene.tmp.xml"
    tmp_robot.write_text(xml)
    try:
        q_eq, u_eq = standing_equilibrium(mujoco.MjModel.from_xml_string(xml))
        scene = (out_dir / "scene_flat.xml").read_text().replace('file="cassie.xml"', f'file="{tmp_robot.name}"')
        tmp_scene.write_text(scene)
        q_stand = settle(load_mjcf(tmp_scene), q_eq, u_eq)
    finally:
        tmp_robot.unlink(missing_ok=True)
        tmp_scene.unlink(missing_ok=True)
    xml = build_xml(urdf_path, keyframe_qpos=q_stand, keyframe_ctrl=u_eq, polycoef=polycoef)
    final = out_dir / "cassie.xml"
    part = final.with_suffix(".xml.part")
    part.write_text(xml)
    part.replace(final)
    return {"path": str(final), "achilles_polycoef": polycoef, "stand_qpos": q_stand.tolist(), "stand_ctrl": u_eq.tolist()}
