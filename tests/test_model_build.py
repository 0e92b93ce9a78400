"""The committed MJCF is what the generator makes from the paper's URDF."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hzd_jax.model import assets, build

from .conftest import URDF


@pytest.mark.skipif(not URDF.exists(), reason="reference URDF not available")
def test_regenerated_model_matches_committed(tmp_path):
    shutil.copy(assets.model_dir() / "scene_flat.xml", tmp_path / "scene_flat.xml")
    build.write_model(URDF, tmp_path)
    new = ET.parse(tmp_path / "cassie.xml").getroot()
    old = ET.parse(assets.robot_path()).getroot()
    key_new, key_old = new.find("keyframe/key"), old.find("keyframe/key")
    for attr in ("qpos", "ctrl"):
        a = np.array(key_new.get(attr).split(), float)
        b = np.array(key_old.get(attr).split(), float)
        np.testing.assert_allclose(a, b, atol=1e-6)
    new.remove(new.find("keyframe"))
    old.remove(old.find("keyframe"))
    assert ET.tostring(new) == ET.tostring(old)


def test_sole_frame_is_right_handed():
    for side in ("left", "right"):
        _, R = build.sole_frame(side)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
