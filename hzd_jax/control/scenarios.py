"""The walking scenarios the controller is judged on (`tests/test_walking.py`, docs/results.md).

Each scenario is a command schedule [(t, vx, vy), ...]: from time t [s] the commanded velocity is
(vx, vy) [m/s]. One segment is a constant command; the joystick changes it every 5 s.
"""

from __future__ import annotations

SCENARIOS: dict[str, list[tuple[float, float, float]]] = {
    "in_place": [(0.0, 0.0, 0.0)],
    "forward_0.5": [(0.0, 0.5, 0.0)],
    "forward_1.0": [(0.0, 1.0, 0.0)],
    "backward_-0.5": [(0.0, -0.5, 0.0)],
    "lateral_+0.3": [(0.0, 0.0, 0.3)],
    "lateral_-0.3": [(0.0, 0.0, -0.3)],
    "diagonal": [(0.0, 0.5, 0.3)],
    "joystick": [(0.0, 0.0, 0.0), (5.0, 0.5, 0.0), (10.0, 0.5, 0.3), (15.0, -0.3, 0.0)],
}


def schedule(name: str) -> dict:
    """The scenario as an `hzd walk --schedule` file's content."""
    return {"segments": [{"t": t, "vx": vx, "vy": vy} for t, vx, vy in SCENARIOS[name]]}
