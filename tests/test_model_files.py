"""The shipped MJCF: what it carries, against the paper's URDF and facts, and how it fails."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import mujoco
import numpy as np
import pytest

from hzd_jax.model import assets, spec

from .conftest import URDF


def test_dimensions_and_names(mj_model):
    m = mj_model
    assert (m.nq, m.nv, m.nu) == (23, 22, 10)
    assert tuple(m.joint(j + 1).name for j in range(16)) == spec.JOINT_NAMES
    assert tuple(m.actuator(a).name for a in range(10)) == spec.ACTUATOR_NAMES
    for s in spec.SIDES:
        for j in spec.LEG_JOINTS:
            assert m.jnt_qposadr[m.joint(f"{s}_{j}").id] == spec.qpos_index(s, j)
            assert m.jnt_dofadr[m.joint(f"{s}_{j}").id] == spec.qvel_index(s, j)


@pytest.mark.skipif(not URDF.exists(), reason="reference URDF not available")
def test_matches_urdf(mj_model):
    """Masses, inertias, limits, torque limits and armature agree with the paper's URDF."""
    m = mj_model
    root = ET.parse(URDF).getroot()
    urdf_mass = sum(float(ln.find("inertial/mass").get("value")) for ln in root.findall("link"))
    assert sum(m.body_mass[1:]) == pytest.approx(urdf_mass, rel=1e-12)
    assert sum(m.body_mass[1:]) == pytest.approx(34.68, abs=0.01)  # CASSIE_FACTS: about 34.7 kg
    gear = {"hip_roll": 25, "hip_yaw": 25, "hip_pitch": 16, "knee": 16, "foot": 50}
    rotor = {t.find("joint").get("name"): float(t.find("actuator/motorInertia").text) for t in root.findall("transmission")}
    for j in root.findall("joint"):
        name = j.get("name")
        side = "left" if name.startswith("Left") else "right"
        suffix = {"HipRoll": "hip_roll", "HipYaw": "hip_yaw", "HipPitch": "hip_pitch", "KneePitch": "knee",
                  "ShinPitch": "shin", "TarsusPitch": "tarsus", "AchillesSpring": "heel_spring", "FootPitch": "foot"}
        pj = suffix[name[len(side):] if side == "right" else name[4:]]
        jid = m.joint(f"{side}_{pj}").id
        lim = j.find("limit")
        np.testing.assert_allclose(m.jnt_range[jid], [float(lim.get("lower")), float(lim.get("upper"))])
        if pj in gear:
            a = m.actuator(f"{side}_{pj}").id
            assert m.actuator_gear[a, 0] == gear[pj]
            assert m.actuator_ctrlrange[a, 1] == pytest.approx(float(lim.get("effort")))
            assert m.dof_armature[m.jnt_dofadr[jid]] == pytest.approx(rotor[name] * gear[pj] ** 2)
        child = m.body(m.jnt_bodyid[jid])
        link = [ln for ln in root.findall("link") if ln.get("name") == j.find("child").get("link")][0]
        assert child.mass[0] == pytest.approx(float(link.find("inertial/mass").get("value")))


def test_springs_and_achilles(mj_model):
    m = mj_model
    for s in spec.SIDES:
        shin, heel = m.joint(f"{s}_shin").id, m.joint(f"{s}_heel_spring").id
        assert (m.jnt_stiffness[shin], m.dof_damping[m.jnt_dofadr[shin]]) == (2300.0, 4.6)
        assert (m.jnt_stiffness[heel], m.dof_damping[m.jnt_dofadr[heel]]) == (2000.0, 4.0)
        assert m.qpos_spring[m.jnt_qposadr[shin]] == 0.0
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    for s in spec.SIDES:
        tid = m.tendon(f"{s}_achilles").id
        # the tendon equality holds L - L(qpos0) = polycoef[0]
        eid = m.equality(f"{s}_achilles").id
        assert m.tendon_length0[tid] + m.eq_data[eid, 0] == pytest.approx(spec.ACHILLES_LENGTH, abs=1e-12)
        assert abs(d.ten_length[tid] - spec.ACHILLES_LENGTH) < 2e-4  # keyframe: rod loaded, stretch < 0.2 mm
        # the rod's ends are the documented connector points
        p1 = d.site_xpos[m.site(f"{s}_thigh_connector").id]
        p2 = d.site_xpos[m.site(f"{s}_heel_spring_end").id]
        assert np.linalg.norm(p1 - p2) == pytest.approx(d.ten_length[tid], abs=1e-12)


def test_contacts_only_feet_and_ground(mj_model):
    m = mj_model
    colliding = [m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    assert sorted(colliding) == sorted(["floor", "left_toe", "left_heel", "right_toe", "right_heel"])
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    # toe and heel 0.14 m apart (foot length l, eq. 4), both touching the ground at the keyframe
    for s in spec.SIDES:
        toe, heel = (d.site_xpos[m.site(f"{s}_{k}").id] for k in ("toe", "heel"))
        assert np.linalg.norm(toe - heel) == pytest.approx(spec.FOOT_LENGTH, abs=1e-9)
        assert toe[0] > heel[0]  # toe forward
        assert abs(toe[2]) < 3e-3 and abs(heel[2]) < 3e-3
    assert d.ncon == 4


def test_springs_at_static_deflection(mj_model):
    """The keyframe is at rest: the held robot's velocities stay ~0 (springs already deflected)."""
    from hzd_jax.model.hold import pd_hold_ctrl

    m = mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    q0, u0 = d.qpos.copy(), d.ctrl.copy()
    assert np.abs(q0[list(spec.SPRING_QPOS["left"])]).min() > 5e-3  # loaded springs are deflected
    for _ in range(200):
        d.ctrl[:] = pd_hold_ctrl(m, d.qpos, d.qvel, q0, np, u0)
        mujoco.mj_step(m, d)
    assert np.abs(d.qvel).max() < 0.05
    assert np.abs(d.qpos[7:] - q0[7:]).max() < 2e-3


@pytest.mark.parametrize("kind", ["flat", "rough", "slope"])
def test_scenes_load_in_mjx(kind):
    from mujoco import mjx

    t = assets.Terrain(kind=kind, amplitude=0.05 if kind == "rough" else 0.0, wavelength=0.5, slope=0.05)
    m = assets.load_model(t)
    mjx.put_model(m)
    if kind == "rough":
        h = m.hfield_data.reshape(m.hfield_nrow[0], m.hfield_ncol[0]) * m.hfield_size[0, 2]
        assert h.max() - h.min() == pytest.approx(0.05, rel=1e-6)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(assets.ModelFileError, match="not found: .*nope.xml"):
        assets.load_mjcf(tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody>")
    with pytest.raises(assets.ModelFileError, match="bad.xml"):
        assets.load_mjcf(bad)
    wrong = tmp_path / "wrong.xml"
    wrong.write_text("<mujoco><worldbody><body><joint type='nonsense'/></body></worldbody></mujoco>")
    with pytest.raises(assets.ModelFileError, match="could not be compiled: .*wrong.xml"):
        assets.load_mjcf(wrong)


def test_model_files_are_package_data(tmp_path):
    """A wheel built from the tree carries the MJCF files (so a plain `pip install .` loads them)."""
    root = assets.model_dir().parent
    if not (root / "pyproject.toml").exists():
        pytest.skip("not a source checkout")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(tmp_path), str(root)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    wheel = next(tmp_path.glob("hzd_jax-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("cassie.xml", "scene_flat.xml", "scene_rough.xml", "scene_slope.xml"):
        assert f"hzd_jax/_models/{f}" in names
