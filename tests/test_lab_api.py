"""The lab from Python with a controller and a plant randomizer of the test's own (nothing of the
package's controllers): `run_sweep(cfg, out, controller=ControllerSpec(...), randomize=fn)`.

The toy controller is a joint PD hold written here, with one scalar parameter `gain` scaling its
torques; a sweep over `controller.gain` in {1, 0} must keep the robot up with the hold and let it
fall with the motors off, and a brax-style randomizer that zeroes every motor's gear must make even
the full hold fall. Each of these outcomes can fail, so the plumbing is checked by physics.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hzd_jax.interface import ControlInfo, ControllerSpec
from hzd_jax.lab import config, sweep
from hzd_jax.model import assets, spec


@dataclasses.dataclass(frozen=True)
class ToyParams:
    """gain: () torque scale [-]; q_ref: (23,) reference pose."""

    gain: jax.Array = dataclasses.field(metadata={"range": (0.0, 2.0), "unit": "-"})
    q_ref: jax.Array = dataclasses.field(metadata={"axis": False})


jax.tree_util.register_dataclass(ToyParams, data_fields=["gain", "q_ref"], meta_fields=[])


@dataclasses.dataclass(frozen=True)
class ToyHold:
    gear: np.ndarray
    u_ff: np.ndarray
    output_names: tuple = spec.ACTUATOR_NAMES

    def init(self, params, obs):
        return jnp.zeros((), jnp.int32)  # counts control steps: explicit state through the engine

    def step(self, params, state, obs):
        qa, va = np.asarray(spec.ACTUATED_QPOS), np.asarray(spec.ACTUATED_QVEL)
        err = obs.qpos[qa] - params.q_ref[qa]
        tau = -1000.0 * err - 10.0 * obs.qvel[va]
        ctrl = params.gain * (self.u_ff + tau / self.gear)
        return ctrl, state + 1, ControlInfo(tracking_error=err, phase=jnp.zeros(()), impact=jnp.zeros((), bool))


def _toy_spec() -> ControllerSpec:
    m = assets.load_model("flat")
    key = m.key("stand")
    params = ToyParams(gain=jnp.ones((), jnp.float32), q_ref=jnp.asarray(key.qpos, jnp.float32))
    return ControllerSpec(controller=ToyHold(np.asarray(m.actuator_gear[:, 0], np.float32),
                                             np.asarray(key.ctrl, np.float32)), params=params, name="toy_hold")


def no_motors(model, keys):
    """A brax-style randomizer: every robot's motors get zero gear."""
    n = keys.shape[0]
    gear = jnp.zeros((n,) + model.actuator_gear.shape, model.actuator_gear.dtype)
    in_axes = jax.tree_util.tree_map(lambda _: None, model).tree_replace({"actuator_gear": 0})
    return model.tree_replace({"actuator_gear": gear}), in_axes


CFG = dict(name="toy", controller={"kind": "python"}, duration=0.3, chunk_size=2, record_hz=100, failure={"min_height": 0.9},
           grid={"controller.gain": [1.0, 0.0]})


@pytest.fixture(scope="module")
def toy_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("toy")
    cfg = config.SweepConfig(**CFG)
    spec_ = _toy_spec()
    plain = sweep.run_sweep(cfg, root / "plain", progress=False, controller=spec_)
    broken = sweep.run_sweep(cfg, root / "broken", progress=False, controller=spec_, randomize=no_motors)
    read = lambda s: sweep.read_table(sweep.Path(s["results"]))  # noqa: E731
    return root, plain, read(plain), broken, read(broken)


def test_own_controller_and_its_axis(toy_runs):
    root, s, t, _, _ = toy_runs
    assert s["rollouts"] == 2
    np.testing.assert_array_equal(t["controller.gain"], [1.0, 0.0])
    assert t["survived"].tolist() == [True, False]  # the hold stands; gain 0 (motors off) falls
    assert t["cause"][1] == "fall"
    meta = sweep.json.loads((root / "plain" / "run.json").read_text())
    assert meta["controller"] == "toy_hold"


def test_own_randomizer_is_applied(toy_runs):
    _, _, t, _, tb = toy_runs
    assert tb["survived"].tolist() == [False, False]  # no motor has any gear: even the full hold falls
    assert tb["fail_time"][0] < 0.3 and t["height_min"][0] > tb["height_min"][0]


def test_bad_axis_of_own_controller(tmp_path):
    cfg = config.SweepConfig(name="toy", controller={"kind": "python"}, duration=0.1, grid={"controller.kd[0]": [1.0]})
    with pytest.raises(ValueError, match="no parameter 'kd'"):
        sweep.run_sweep(cfg, tmp_path / "x", progress=False, controller=_toy_spec())


def test_python_config_is_validated_at_construction():
    with pytest.raises(config.ConfigError, match=r"^SweepConfig: key 'grid.plant.mass_scale\[0\]': expected a number"):
        config.SweepConfig(grid={"plant.mass_scale": [-1.0]})
    with pytest.raises(config.ConfigError, match=r"^SweepConfig: key 'grid.bogus': unknown parameter"):
        config.SweepConfig(grid={"bogus": [1.0]})
    with pytest.raises(config.ConfigError, match=r"^SweepConfig: key 'duration'"):
        config.SweepConfig(duration=-1.0)
