"""Hand-built PyBullet worlds for primitive tests: one object placed, settled and seen from a fixed view."""

from __future__ import annotations

import numpy as np

from perception.frame import look_at

VIEW = look_at(np.array([0.0, -0.45, 0.45]), np.array([0.0, 0.0, 0.0]))


def place(world, catalogue, name: str, position=(0.0, 0.0, 0.05), target: bool = True) -> int:
    """Add `name` at `position`, let it settle, make it the target (unless not) and look at it from VIEW."""
    object_id = world.add(catalogue[name], position)
    world.sim.settle(world.bodies())
    if target:
        world.target_id = object_id
    world.look_from(VIEW)
    return object_id
