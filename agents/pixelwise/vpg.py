"""Target-Oriented VPG: Grasping the Invisible's target-conditioned push and grasp Q-maps, greedy over both.

VPG (Zeng et al. 2018) with the target mask as an extra input (Yang et al. 2019): a colour trunk
and a geometry trunk, a 1x1-conv head per primitive, 16 rotations; the primitive with the higher
max Q runs at its argmax. Rewards are Grasping the Invisible's (`agents.pixelwise.rewards`), with its
hindsight relabelling of grasps that lifted another object.
"""

from __future__ import annotations

import numpy as np

from agents.pixelwise.base import BRANCH_LABELS, QMapAgent
from agents.pixelwise.observation import PixelObservation


class TargetOrientedVPGAgent(QMapAgent):
    """Greedy argmax over the push and grasp Q-maps."""

    name = "vpg"
    primitives = ("push", "grasp")
    network = {"class": "TwoStreamQNet", "kwargs": {"width": 48, "hidden": 32}}
    hindsight = True

    def choose_branch(self, observation: PixelObservation, best: np.ndarray, maps: np.ndarray,
                      step: int | None) -> tuple[int, str, np.ndarray | None]:
        branch = int(np.argmax(best))
        other = 1 - branch
        why = (f"max Q {BRANCH_LABELS[self.primitives[branch]]} {best[branch]:.3f} >= "
               f"{BRANCH_LABELS[self.primitives[other]]} {best[other]:.3f}")
        return branch, why, None
