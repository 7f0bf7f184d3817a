"""Grasp candidates executed in the simulator, to measure what their scores are worth.

For each scene of a seeded suite, the best-scoring candidate of a few randomly drawn visible
objects is executed from the same saved physics state (`saveState`/`restoreState`), so each
attempt sees the scene as the scorer saw it, and its outcome (did that object end up lifted
15 cm?) is recorded beside its score and score features.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from envs.objects import ObjectSpec, builtin_catalogue
from envs.primitives import attempt_grasp
from envs.scenes import SceneSpec, build_scene
from envs.world import World
from perception.frame import Frame
from perception.grasp_types import Grasp
from perception.task import CALIBRATION_SUITE_SEED, OBJECT_COUNTS


@dataclass(frozen=True)
class GraspTrial:
    """One executed candidate."""

    num_objects: int
    scene: int
    object_id: int
    is_target: bool
    score: float
    lifted: bool
    reason: str
    features: dict


def grasp_trials(propose: Callable[[Frame], list[Grasp]], counts: tuple[int, ...] = OBJECT_COUNTS,
                 suite_seed: int = CALIBRATION_SUITE_SEED, per_scene: int = 5,
                 catalogue: dict[str, ObjectSpec] | None = None) -> Iterator[GraspTrial]:
    """Endless stream of trials over scenes (0, 1, 2, ...) of each count in turn; take as many as needed."""
    catalogue = catalogue or builtin_catalogue()
    world = World()
    try:
        scene = 0
        while True:
            for n in counts:
                rng = np.random.default_rng([suite_seed, n, scene, 7])
                build_scene(world, SceneSpec(n, scene, suite_seed), catalogue)
                frame = world.observe()
                best: dict[int, Grasp] = {}
                for grasp in propose(frame):  # best first: keep each object's top candidate
                    best.setdefault(grasp.object_id, grasp)
                chosen = [best[i] for i in rng.permutation(sorted(best))[:per_scene]]
                state = world.sim.client.saveState()
                for grasp in chosen:
                    world.sim.client.restoreState(state)
                    lifted, reason = attempt_grasp(world, grasp.pose, grasp.width)
                    yield GraspTrial(n, scene, grasp.object_id, grasp.object_id == world.target_id,
                                     float(grasp.score), lifted == grasp.object_id, reason,
                                     dict(grasp.details.get("features", {})))
                    world.look_from(world.view_pose)
                world.sim.client.removeState(state)
            scene += 1
    finally:
        world.close()
