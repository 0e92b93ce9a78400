"""Per-robot plant randomization against MuJoCo C: masses, springs, friction, gears, damping,
and the terrain geometry measured by ray casts (mj_ray) and an independently loaded scene."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hzd_jax.lab import config, plant
from hzd_jax.model import assets


def _sample(**kw):
    p = {k: s.default for k, s in config.PARAMS.items()}
    p.update({k.replace("__", "."): v for k, v in kw.items()})
    return p


def _apply(m, fields, i):
    """A C model with robot i's fields (mj_setConst: MuJoCo C poses static geoms there)."""
    m = m.__copy__()
    for f, v in fields.items():
        getattr(m, f)[...] = v[i]
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


def _ground_z(m, x, y):
    """Height of the first geom below (x, y) hit by a downward ray from z = 2 m (robot geoms excluded)."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    gid = np.array([-1], np.int32)
    dist = mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), None, 1, m.body("pelvis").id, gid)
    # flg_static=1 and bodyexclude=pelvis; the ray starts above the robot only where the robot is not (|x| > 0.3)
    return 2.0 - dist, int(gid[0])


def test_mismatch_fields():
    m = plant.scene_model("plane")
    ids = plant.scene_ids(m)
    s = [_sample(), _sample(plant__mass_scale=1.2, plant__inertia_scale=0.5, plant__spring_scale=0.7,
                            plant__friction=0.4, plant__motor_scale=0.8, plant__damping_scale=3.0),
         _sample(plant__mass_scale=1.2)]
    f = plant.randomize(m, "plane", s)
    b = ids.robot_bodies
    nominal_mass = m.body_mass[b].sum()
    assert f["body_mass"][1][b].sum() == pytest.approx(1.2 * nominal_mass, rel=1e-12)
    assert f["body_subtreemass"][1][m.body("pelvis").id] == pytest.approx(1.2 * nominal_mass, rel=1e-12)  # recomputed
    np.testing.assert_allclose(f["body_inertia"][1][b], 0.6 * m.body_inertia[b], rtol=1e-12)
    np.testing.assert_allclose(f["jnt_stiffness"][1][ids.spring_joints], 0.7 * m.jnt_stiffness[ids.spring_joints])
    np.testing.assert_allclose(f["geom_friction"][1][ids.colliding, 0], 0.4)
    np.testing.assert_allclose(f["actuator_gear"][1][:, 0], 0.8 * m.actuator_gear[:, 0])
    np.testing.assert_allclose(f["dof_damping"][1], 3.0 * m.dof_damping)
    # the nominal sample reproduces the nominal model, and m itself is untouched
    for k, v in f.items():
        np.testing.assert_allclose(v[0], getattr(m, k), rtol=1e-12, err_msg=k)
    # derived constants: equal to what MuJoCo's compiler computes for a model built with scaled masses
    sp = mujoco.MjSpec.from_file(str(assets.model_dir() / assets.SCENES["flat"]))
    for body in sp.bodies:
        if body.name != "world":
            body.mass *= 1.2
            body.inertia = [1.2 * v for v in body.inertia]
            body.fullinertia = [1.2 * v for v in body.fullinertia]
    ref = sp.compile()
    np.testing.assert_allclose(ref.body_mass, f["body_mass"][2], rtol=1e-12)
    for k in ("body_subtreemass", "body_invweight0", "dof_invweight0", "tendon_invweight0", "actuator_acc0"):
        np.testing.assert_allclose(f[k][2], getattr(ref, k), rtol=1e-6, err_msg=k)
    assert not np.allclose(f["dof_invweight0"][2], f["dof_invweight0"][0], rtol=1e-3)


def test_terrain_geometry_by_ray_casts():
    m = plant.scene_model("plane")
    s = [_sample(terrain__kind="slope", terrain__slope=10.0)]
    ms = _apply(m, plant.randomize(m, "plane", s), 0)
    for x in (-2.0, 1.0, 3.0):
        z, g = _ground_z(ms, x, 1.0)
        assert g == ms.geom("floor").id and z == pytest.approx(np.tan(np.deg2rad(10.0)) * x, abs=1e-9)
    m = plant.scene_model("step")
    for h in (0.08, -0.06):
        s = [_sample(terrain__kind="step", terrain__step_height=h, terrain__step_distance=0.7)]
        ms = _apply(m, plant.randomize(m, "step", s), 0)
        for x in (-1.0, 0.6, 0.8, 2.0):
            z, _ = _ground_z(ms, x, 1.0)
            assert z == pytest.approx(plant.ground_height("step", np.array(x), np.array(1.0), s[0]), abs=1e-9)
            assert z == pytest.approx(h if x > 0.7 else 0.0, abs=1e-9)
    # no step: the box is out of the way
    s = [_sample(terrain__kind="step", terrain__step_height=0.0)]
    ms = _apply(m, plant.randomize(m, "step", s), 0)
    assert _ground_z(ms, 1.0, 1.0) == (pytest.approx(0.0, abs=1e-9), ms.geom("floor").id)


def test_rough_matches_assets_scene():
    """Heights generated per robot equal those of assets.load_model(Terrain('rough', ...))."""
    m = plant.scene_model("rough")
    p = _sample(terrain__kind="rough", terrain__amplitude=0.1, terrain__wavelength=0.8, terrain__seed=3)
    ms = _apply(m, plant.randomize(m, "rough", [p]), 0)
    ref = assets.load_model(assets.Terrain(kind="rough", amplitude=0.1, wavelength=0.8, seed=3))
    mujoco.mj_setConst(ref, mujoco.MjData(ref))  # MuJoCo C poses static geoms here
    zs = []
    for x, y in ((2.05, 1.3), (-3.4, 2.2), (4.0, -4.1), (1.5, 0.5)):
        z, _ = _ground_z(ms, x, y)
        zr, _ = _ground_z(ref, x, y)
        assert z == pytest.approx(zr, abs=1e-9)
        zs.append(z)
    assert np.ptp(zs) > 0.01  # it is rough


def test_initial_pose_clears_the_slope():
    m = plant.scene_model("plane")
    ids = plant.scene_ids(m)
    for slope in (-12.0, 0.0, 12.0):
        p = _sample(terrain__kind="slope", terrain__slope=slope)
        ms = _apply(m, plant.randomize(m, "plane", [p]), 0)
        d = mujoco.MjData(ms)
        d.qpos[:] = plant.initial_qpos(m, [p])[0]
        mujoco.mj_forward(ms, d)
        pts = d.site_xpos[ids.toe_heel_sites]
        gap = pts[:, 2] - plant.ground_height("slope", pts[:, 0], pts[:, 1], p)
        assert gap.min() > -2.5e-3  # no deeper than the keyframe's settled contact (2 mm)
        assert gap.min() < 3e-3 or slope != 0.0
