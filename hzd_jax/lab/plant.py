"""The simulated plant of a sweep: scenes, per-robot model randomization, pushes, initial states.

Terrain kinds map to three scene *structures* (one compiled rollout each):

    'plane': flat ground; 'flat' and 'slope' (the floor's orientation is a batched field)
    'step' : flat ground plus one box: a step-up (box of height h beyond x0) or a
             step-down (floor lowered by |h|, the robot starts on a box that ends at x0)
    'rough': the heightfield scene; heights (amplitude, wavelength, seed) are a batched field

Everything else a robot varies is a field of its own mjx.Model, batched with
`in_axes` like MuJoCo Playground's randomizers: body masses and inertias (scaled
together), spring stiffness, friction, motor gear, joint damping, and the terrain
geometry. After scaling, `mj_setConst` recomputes what MuJoCo derives from them
(body_subtreemass, the invweight0 fields that set constraint impedances,
actuator_acc0), per robot, in MuJoCo C.
"""

from __future__ import annotations

import numpy as np

from ..model import assets, spec
from ..sim.engine import SceneIds, scene_ids  # noqa: F401 (re-exported for the lab)

GROUPS = {"flat": "plane", "slope": "plane", "step": "step", "rough": "rough"}

#: Model fields a sweep batches per robot (leading axis); all others are shared.
BATCHED_FIELDS = (
    "body_mass", "body_inertia", "body_subtreemass", "body_invweight0", "dof_invweight0",
    "tendon_invweight0", "actuator_acc0", "jnt_stiffness", "dof_damping", "geom_friction",
    "actuator_gear", "geom_pos", "geom_quat", "geom_size",
)
#: Extra batched field of the 'rough' structure.
HFIELD_FIELD = "hfield_data"

#: Size of the step box in x and y (half extents, [m]) and its largest half height.
STEP_BOX_HALF = (5.0, 5.0, 0.15)


def scene_model(group: str):
    """The nominal mujoco.MjModel of a scene structure ('plane', 'step', 'rough')."""
    import mujoco

    if group == "plane":
        return assets.load_model("flat")
    if group == "rough":
        return assets.load_model("rough")
    if group == "step":
        sp = mujoco.MjSpec.from_file(str(assets.model_dir() / assets.SCENES["flat"]))
        floor = sp.geom("floor")
        g = sp.worldbody.add_geom()
        g.name = "step"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = list(STEP_BOX_HALF)
        g.pos = [0.0, 0.0, -10.0]
        g.contype, g.conaffinity, g.condim = 0, 1, 3
        g.friction = list(floor.friction)
        g.rgba = [0.55, 0.5, 0.4, 1.0]
        m = sp.compile()
        assets.set_friction(m, 1.0)
        return m
    raise ValueError(f"unknown scene structure {group!r}; expected one of {sorted(set(GROUPS.values()))}")


def ground_height(kind: str, x: np.ndarray, y: np.ndarray, p: dict) -> np.ndarray:
    """Height of the ground under world points (x, y) for a robot's terrain parameters p [m]."""
    if kind == "slope":
        return np.tan(np.deg2rad(p["terrain.slope"])) * x
    if kind == "step":
        return np.where(x >= p["terrain.step_distance"], p["terrain.step_height"], 0.0)
    return np.zeros_like(x)  # flat; rough is level within 1 m of the origin


def randomize(m_nominal, group: str, samples: list[dict]):
    """Per-robot model fields for a list of parameter dicts (one per robot).

    Returns a dict field -> (n, ...) NumPy array for every field in BATCHED_FIELDS
    (plus hfield_data for 'rough'). `m_nominal` is left unchanged.
    """
    import mujoco

    m = m_nominal.__copy__()
    d = mujoco.MjData(m)
    ids = scene_ids(m)
    fields = BATCHED_FIELDS + ((HFIELD_FIELD,) if group == "rough" else ())
    nominal = {f: np.array(getattr(m_nominal, f)) for f in fields}
    out = {f: np.empty((len(samples),) + nominal[f].shape, nominal[f].dtype) for f in fields}
    hid = 0
    heights: dict[tuple, np.ndarray] = {}  # rough terrains by (amplitude, wavelength, seed): generated once
    for i, p in enumerate(samples):
        for f in fields:
            getattr(m, f)[...] = nominal[f]
        b = ids.robot_bodies
        m.body_mass[b] = nominal["body_mass"][b] * p["plant.mass_scale"]
        m.body_inertia[b] = nominal["body_inertia"][b] * (p["plant.mass_scale"] * p["plant.inertia_scale"])
        m.jnt_stiffness[ids.spring_joints] = nominal["jnt_stiffness"][ids.spring_joints] * p["plant.spring_scale"]
        m.dof_damping[:] = nominal["dof_damping"] * p["plant.damping_scale"]
        m.geom_friction[ids.colliding, 0] = p["plant.friction"]
        m.actuator_gear[:, 0] = nominal["actuator_gear"][:, 0] * p["plant.motor_scale"]
        kind = p["terrain.kind"]
        if kind == "slope":
            q = np.zeros(4)
            mujoco.mju_axisAngle2Quat(q, np.array([0.0, 1.0, 0.0]), -np.deg2rad(p["terrain.slope"]))
            m.geom_quat[ids.floor] = q
        if kind == "step":
            h, x0 = p["terrain.step_height"], p["terrain.step_distance"]
            hx, hy, _ = STEP_BOX_HALF
            if abs(h) < 1e-4:  # no step: bury the box
                m.geom_pos[ids.step] = (0.0, 0.0, -10.0)
            else:
                m.geom_size[ids.step] = (hx, hy, abs(h) / 2)
                m.geom_pos[ids.step] = (x0 + hx if h > 0 else x0 - hx, 0.0, h / 2)
                if h < 0:
                    m.geom_pos[ids.floor, 2] = h
        if kind == "rough":
            nrow, ncol = m.hfield_nrow[hid], m.hfield_ncol[hid]
            sx, sy, sz, _ = m.hfield_size[hid]
            amp = p["terrain.amplitude"]
            key = (amp, p["terrain.wavelength"], int(p["terrain.seed"]))
            if key not in heights:
                hf = assets.heightfield(nrow, ncol, (sx, sy), amp, key[1], key[2])
                heights[key] = (hf * amp / sz).reshape(-1)
            m.hfield_data[:] = heights[key]
            gid = int(np.nonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD)[0][0])
            m.geom_pos[gid, 2] = -0.5 * amp
        mujoco.mj_setConst(m, d)
        for f in fields:
            out[f][i] = getattr(m, f)
    return out


def batched_model(m_nominal, fields: dict):
    """(mjx.Model with batched fields, in_axes pytree) for jax.vmap over robots."""
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    mx = mjx.put_model(m_nominal)
    in_axes = jax.tree_util.tree_map(lambda _: None, mx)
    repl = {f: jnp.asarray(v, dtype=getattr(mx, f).dtype) for f, v in fields.items()}
    mx = mx.tree_replace(repl)
    in_axes = in_axes.tree_replace({f: 0 for f in fields})
    return mx, in_axes


def initial_qpos(m_nominal, samples: list[dict], qpos: np.ndarray | None = None) -> np.ndarray:
    """(n, nq) start configurations raised by the largest ground height under each robot's toe and
    heel points (slopes, steps). qpos: (n, nq) configurations on level ground (e.g. a gait's initial
    state); None = the 'stand' keyframe (settled at rest on level ground) for every robot."""
    import mujoco

    d = mujoco.MjData(m_nominal)
    ids = scene_ids(m_nominal)
    if qpos is None:
        mujoco.mj_resetDataKeyframe(m_nominal, d, m_nominal.key("stand").id)
        mujoco.mj_forward(m_nominal, d)
        pts = [d.site_xpos[ids.toe_heel_sites].copy()] * len(samples)
        out = np.repeat(d.qpos[None].copy(), len(samples), axis=0)
    else:
        out = np.array(qpos, float).reshape(len(samples), m_nominal.nq)
        pts = []
        for q in out:
            d.qpos[:] = q
            mujoco.mj_kinematics(m_nominal, d)
            pts.append(d.site_xpos[ids.toe_heel_sites].copy())
    for i, p in enumerate(samples):
        g = ground_height(p["terrain.kind"], pts[i][:, 0], pts[i][:, 1], p)
        out[i, 2] += max(float(g.max()), 0.0)
    return out


def merge_randomized(mx, in_axes, randomize, rollout_ids, seed: int):
    """(mx, in_axes) with a user's brax-style randomizer applied: `randomize(model, keys)` gets the
    unbatched nominal mjx.Model of the scene and one PRNG key per robot ((n, 2), derived from the sweep's
    noise seed and the rollout ids, so independent of chunking) and returns (batched model, in_axes).
    The fields it batches take its values; the config's plant axes set the others."""
    import jax
    import jax.numpy as jnp

    nominal = jax.tree_util.tree_map(lambda a, ax: a if ax is None else a[0], mx, in_axes,
                                     is_leaf=lambda x: x is None)
    base = jax.random.fold_in(jax.random.PRNGKey(seed), 0x5EED)
    keys = jax.vmap(lambda r: jax.random.fold_in(base, r))(jnp.asarray(rollout_ids, jnp.uint32))
    mu, au = randomize(nominal, keys)
    leaves, tree = jax.tree_util.tree_flatten(mx)
    axes = tree.flatten_up_to(in_axes)
    uleaves = tree.flatten_up_to(mu)
    uaxes = tree.flatten_up_to(au)
    out_l, out_a = [], []
    for lv, ax, ul, ua in zip(leaves, axes, uleaves, uaxes):
        if ua is None:
            out_l.append(lv)
            out_a.append(ax)
        else:
            out_l.append(ul)
            out_a.append(0)
    return jax.tree_util.tree_unflatten(tree, out_l), jax.tree_util.tree_unflatten(tree, out_a)
