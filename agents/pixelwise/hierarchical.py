"""Hierarchical Policy Learning (Zenkri, Vien, Neumann 2022): a learned high level over learned pixel-wise low levels.

Mechanical search as a hierarchical POMDP. The low level is a push and a grasp Q-map (the VPG
two-stream network, trained on Grasping the Invisible's dense rewards) choosing where and at which
angle. The high level is a small Q-network choosing the primitive from a summary of the step
(`summary_features`: each branch's best Q, the best grasp Q on the target, how much of the target
is seen and how crowded it is, how much of the workspace is seen), trained by Q-learning on the
env's own task reward (+1 extracted, -0.001 a motion, -0.1 infeasible: the env's reward / 1000) with
a longer horizon (gamma 0.9) than the low level (0.5). Both learn from the same transitions.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from agents.common.qlearning import Learner, Rows
from agents.common.replay import ReplayBuffer
from agents.pixelwise.base import BRANCH_LABELS, QMapAgent
from agents.pixelwise.observation import PixelObservation
from agents.pixelwise.rewards import ring_occupancy

FEATURES = ("q_push", "q_grasp", "q_grasp_target", "target_seen", "target_cells", "ring_occupancy", "observed")
"""The high level's input, in order."""
HIGH_LEVEL_GAMMA = 0.9
TASK_REWARD_SCALE = 1e-3
"""The env's reward times this is the high level's reward."""


def summary_features(observation: PixelObservation, best: np.ndarray, maps: np.ndarray) -> np.ndarray:
    """FEATURES of one step; `best` and `maps` are (push, grasp)'s masked best Q and Q-maps."""
    target = observation.target
    seen = bool(target.any())
    q_grasp_target = float(np.where(target[None], maps[1], -np.inf).max()) if seen else 0.0
    return np.array([best[0], best[1], q_grasp_target, float(seen), min(1.0, target.sum() / 50.0),
                     ring_occupancy(observation), observation.observed.mean()], dtype=np.float32)


class HierarchicalAgent(QMapAgent):
    """A learned high level (`HighLevelQNet` over `summary_features`) picks push or grasp; the Q-maps pick where."""

    name = "hierarchical"
    primitives = ("push", "grasp")
    network = {"class": "TwoStreamQNet", "kwargs": {"width": 48, "hidden": 32}}

    @classmethod
    def network_configs(cls) -> dict[str, dict[str, Any]]:
        high = {"class": "HighLevelQNet", "kwargs": {"features": len(FEATURES), "primitives": len(cls.primitives)}}
        return super().network_configs() | {"high_level": high}

    def choose_branch(self, observation: PixelObservation, best: np.ndarray, maps: np.ndarray,
                      step: int | None) -> tuple[int, str, np.ndarray | None]:
        features = summary_features(observation, best, maps)
        with torch.no_grad():
            q = self.networks["high_level"](torch.as_tensor(features)[None])[0].numpy()
        branch = int(np.argmax(q))
        self.features = features
        names = [BRANCH_LABELS[p] for p in self.primitives]
        why = (f"high level Q {names[branch]} {q[branch]:.3f} >= {names[1 - branch]} {q[1 - branch]:.3f} "
               f"(target {'seen, ' + str(int(observation.target.sum())) + ' cells' if features[3] else 'unseen'}, "
               f"ring {100 * features[5]:.0f}% occupied)")
        return branch, why, None

    def learners(self) -> dict[str, Learner]:
        net = self.networks["high_level"]
        high = Learner(net, torch.optim.Adam(net.parameters(), lr=self.settings.learning_rate),
                       ReplayBuffer(self.settings.replay_capacity), HIGH_LEVEL_GAMMA, self._high_q, self._high_next,
                       replay_batch=16)
        return super().learners() | {"high_level": high}

    @staticmethod
    def _high_q(net: nn.Module, rows: Rows) -> torch.Tensor:
        q = net(torch.as_tensor(rows["features"]))
        return q[torch.arange(len(q)), torch.as_tensor(rows["branch"], dtype=torch.long)]

    @staticmethod
    def _high_next(net: nn.Module, rows: Rows) -> torch.Tensor:
        return net(torch.as_tensor(rows["next_features"])).max(dim=1).values

    def samples(self, before: PixelObservation, action: np.ndarray, after: PixelObservation, env_reward: float,
                info: dict[str, Any], terminated: bool) -> dict[str, list[dict[str, Any]]]:
        rows = super().samples(before, action, after, env_reward, info, terminated)
        maps = self.q_maps(after)
        next_features = summary_features(after, maps.reshape(len(self.primitives), -1).max(axis=1), maps)
        rows["high_level"] = [{"features": self.features, "branch": int(action[0]), "next_features": next_features,
                               "reward": np.float32(env_reward * TASK_REWARD_SCALE), "done": np.float32(terminated)}]
        return rows
