"""Reference agents with nothing learned: Algorithm 1 with constant thresholds, and random skills."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.thresholds.wrappers import SkillEnv, ThresholdEnv
from perception.grasp_scoring import DEFAULT_SCORER

TUNED_THRESHOLDS = {"learned": (0.15, 0.2), "analytic": (0.3, 0.5)}
"""Per grasp scorer, the (tau1, tau2) that won the grid search on validation suite 1: the learned scorer's under
`realistic` sensing (25 scenes per count, docs/results/threshold-grid), the analytic one's under `ideal` (15)."""


class FixedThresholdAgent:
    """Algorithm 1 with constant (tau1, tau2): what learning the thresholds adds is measured against it.

    `tau2_unseen`, if given, replaces tau2 while the target mask (observation channel 0) is empty: a
    context rule a threshold policy could learn from what it sees ("look before removing"), to measure
    how much context-dependent thresholds could add over constant ones.

    The default thresholds are the scorer's winner of the grid search on the validation suite
    (`xpgrl tune thresholds --scenes 25 --suite-seed 1 --sensing realistic`, `TUNED_THRESHOLDS`; docs/results/threshold-grid).
    """

    name = "fixed-threshold"

    @classmethod
    def option_defaults(cls, options: dict[str, Any]) -> dict[str, float]:
        """The thresholds an agent built with `options` takes when not given (they depend on the scorer)."""
        tau1, tau2 = TUNED_THRESHOLDS.get(options.get("scorer", DEFAULT_SCORER), TUNED_THRESHOLDS[DEFAULT_SCORER])
        return {"tau1": tau1, "tau2": tau2}

    def __init__(self, tau1: float | None = None, tau2: float | None = None, tau2_unseen: float | None = None,
                 scorer: str = DEFAULT_SCORER, seed: int = 0) -> None:
        tuned = self.option_defaults({"scorer": scorer})  # a model folder's: the shipped learned model's
        tau1 = tuned["tau1"] if tau1 is None else tau1
        tau2 = tuned["tau2"] if tau2 is None else tau2
        tau2_unseen = tau2 if tau2_unseen is None else tau2_unseen
        if not all(0.0 <= tau <= 1.0 for tau in (tau1, tau2, tau2_unseen)):
            raise ValueError(f"thresholds must lie in [0, 1], got tau1={tau1}, tau2={tau2}, tau2_unseen={tau2_unseen}")
        self.tau1, self.tau2, self.tau2_unseen = tau1, tau2, tau2_unseen
        self.scorer = scorer
        self._action = np.array([2 * tau1 - 1, 2 * tau2 - 1], dtype=np.float32)
        self._unseen_action = np.array([2 * tau1 - 1, 2 * tau2_unseen - 1], dtype=np.float32)

    def wrap(self, env: gym.Env) -> gym.Env:
        return ThresholdEnv(env, scorer=self.scorer)

    def predict(self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        target_seen = np.asarray(observation)[0].any()
        return (self._action if target_seen else self._unseen_action).copy(), state


class RandomAgent:
    """A uniformly random feasible skill (grasp target, remove occluder, next-best view): a floor for every metric."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.env: SkillEnv | None = None

    def begin_episode(self, episode_seed: int) -> None:
        """Reseed per episode, so an episode's draws do not depend on which worker ran what before."""
        self.rng = np.random.default_rng([self.seed, episode_seed])

    def wrap(self, env: gym.Env) -> gym.Env:
        self.env = SkillEnv(env)
        return self.env

    def predict(self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        assert self.env is not None, "call wrap(env) first"
        feasible = np.flatnonzero(self.env.feasible_skills())
        return np.array(int(self.rng.choice(feasible))), state


class RandomAnyAgent(RandomAgent):
    """A uniformly random skill of the three, vetted or not: what perception offers, or an infeasible pick.

    The second floor beside `random`: a skill with nothing to act on (no target grasp, no occluder grasp)
    is still chosen, and runs as the env's infeasible motion (-100, recorded with its reason), so the gap to
    `random` is what vetting the primitives alone gives.
    """

    name = "random-any"

    def predict(self, observation: Any, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        assert self.env is not None, "call wrap(env) first"
        return np.array(int(self.rng.integers(self.env.action_space.n))), state
