"""What every agent is: Stable-Baselines3's structural `predict` contract plus the env wrapper it acts through."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np


@runtime_checkable
class Agent(Protocol):
    """An agent acts on the shared env through its own action wrapper.

    `wrap(env)` turns the raw `xpgrl/MechanicalSearch-v0` env into the one whose observations and
    actions `predict` speaks (thresholds, discrete skills, pixel primitives, ...). Anything with SB3's
    `predict(obs, state, episode_start, deterministic) -> (action, state)` fits, an SB3 model included.
    An agent that draws random numbers also has `begin_episode(episode_seed)`, called before each
    episode, so results do not depend on how episodes are spread over workers.
    """

    name: str

    def wrap(self, env: gym.Env) -> gym.Env: ...

    def predict(self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]: ...
