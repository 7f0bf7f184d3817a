"""MPGNet (Li et al. 2024): move, push and grasp Q-map branches, a human-intuition heuristic choosing the branch.

The three branches share a MobileNetV3-style extractor over the heightmap with the target mask
(`MobileQNet`); "move" is the env's remove primitive (pick an obstacle up, put it out of the way).
Training is staged: for the first `GRASP_STAGE_STEPS` steps only the grasp branch acts and learns
(the paper trains grasping first); then the heuristic chooses among all three. The heuristic:

1. target out of sight: move an obstacle (whatever is taken away may have hidden it);
2. target seen and free (few objects in the ring around it) or a confident target grasp: grasp it;
3. target seen but hemmed in: move a neighbour if the move branch is more confident than the push
   branch, else push next to the target to loosen the clutter.

Grasps are restricted to the target's cells, moves to the objects in its ring, pushes to the ring,
whenever the target is seen.
"""

from __future__ import annotations

import numpy as np

from agents.pixelwise.base import QMapAgent
from agents.pixelwise.observation import PixelObservation
from agents.pixelwise.rewards import ring, ring_occupancy

GRASP_STAGE_STEPS = 300
"""Training steps of stage 1 (the grasp branch alone)."""
TARGET_SEEN_CELLS = 3
"""The target counts as seen with at least this many visible cells (~1 cm^2)."""
FREE_RING = 0.35
"""The target is free when less than this share of the ring around it holds objects."""
CONFIDENT_GRASP = 0.7
"""A target grasp this confident is taken however crowded the target is."""


def heuristic(target_cells: int, occupancy: float, q_grasp_target: float, q_push: float, q_move: float) -> tuple[str, str]:
    """The branch ("grasp", "push" or "move") and why, from what a person would look at (module docstring)."""
    if target_cells < TARGET_SEEN_CELLS:
        return "move", "target out of sight: move an obstacle away"
    if occupancy < FREE_RING:
        return "grasp", f"target seen and free (ring {100 * occupancy:.0f}% occupied < {100 * FREE_RING:.0f}%): grasp it"
    if q_grasp_target >= CONFIDENT_GRASP:
        return "grasp", f"target hemmed in, but its grasp Q {q_grasp_target:.2f} >= {CONFIDENT_GRASP}: grasp it"
    hemmed = f"target hemmed in (ring {100 * occupancy:.0f}% occupied)"
    if q_move >= q_push:
        return "move", f"{hemmed}: move a neighbour (Q {q_move:.2f} >= push {q_push:.2f})"
    return "push", f"{hemmed}: push beside it (Q {q_push:.2f} > move {q_move:.2f})"


class MPGNetAgent(QMapAgent):
    """Move / push / grasp branches, the branch chosen by `heuristic`."""

    name = "mpgnet"
    primitives = ("remove", "push", "grasp")
    network = {"class": "MobileQNet", "kwargs": {"width": 40, "hidden": 32}}

    def choose_branch(self, observation: PixelObservation, best: np.ndarray, maps: np.ndarray,
                      step: int | None) -> tuple[int, str, np.ndarray | None]:
        move, push, grasp = range(3)
        if step is not None and step < GRASP_STAGE_STEPS:
            return grasp, f"stage 1 (step {step} < {GRASP_STAGE_STEPS}): the grasp branch alone", None
        target = observation.target
        seen = int(target.sum()) >= TARGET_SEEN_CELLS
        q_grasp_target = float(np.where(target[None], maps[grasp], -np.inf).max()) if seen else -np.inf
        q_ring = {k: float(np.where(ring(target)[None], maps[k], -np.inf).max()) if seen else float(best[k]) for k in (move, push)}
        label, why = heuristic(int(target.sum()), ring_occupancy(observation), q_grasp_target, q_ring[push], q_ring[move])
        if not seen:
            return move, why, None
        if label == "grasp":
            return grasp, why, target
        around = ring(target)
        if label == "push":
            return push, why, around
        neighbours = np.unique(observation.instance[around & (observation.instance > 0) & ~target])
        return move, why, np.isin(observation.instance, neighbours) & (observation.instance > 0)
