"""Episode calibration of the learned scorer: the grasps agents execute are the best of many candidates,
and the isolated-attempt probability of a maximum over-states its chance (the winner's curse).

This refits, per kind (target grasps, grasps on other objects), one slope and offset on the
log-odds of the scores the agents acted on, against whether the grasp lifted its object, from
episodes of the training suite only (`xpgrl grasp-model recalibrate`). The map is monotone, so it
keeps every ranking; it changes what a threshold on the score means, so agents are tuned and
trained after it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from perception.grasp_model import ModelConfig
from perception.grasp_model_fit import platt_fit

MIN_GRASPS_PER_KIND = 30
"""Fewer executed grasps of a kind (or only one outcome among them) cannot fit its two numbers."""

_EDGE = 1e-6
"""Scores are clipped this far inside (0, 1) before taking their log-odds."""


def log_odds(scores: np.ndarray) -> np.ndarray:
    """Log-odds of probabilities, clipped so that a recorded 0 or 1 stays finite."""
    p = np.clip(np.asarray(scores, dtype=np.float64), _EDGE, 1.0 - _EDGE)
    return np.log(p / (1.0 - p))


def fit_episode_calibration(config: ModelConfig, scores: np.ndarray, is_target: np.ndarray,
                            lifted: np.ndarray) -> ModelConfig:
    """`config` with its episode maps refitted on executed grasps that `config`'s scorer scored.

    The new map is fitted on the recorded scores and composed with the map `config` already has,
    so recalibrating a recalibrated model refines it. ValueError (one line) when a kind has too few
    grasps or only one outcome.
    """
    scores, lifted = np.asarray(scores, dtype=np.float64), np.asarray(lifted, dtype=bool)
    is_target = np.asarray(is_target, dtype=bool)
    maps = {}
    for kind, mask, (old_slope, old_offset) in (("target", is_target, config.episode_target),
                                                ("other", ~is_target, config.episode_other)):
        n, lifts = int(mask.sum()), int(lifted[mask].sum())
        if n < MIN_GRASPS_PER_KIND or lifts in (0, n):
            raise ValueError(f"{kind} grasps: {n} executed, {lifts} lifted; need at least "
                             f"{MIN_GRASPS_PER_KIND} with both outcomes to recalibrate")
        slope, offset = platt_fit(log_odds(scores[mask]), lifted[mask])
        maps[kind] = (slope * old_slope, slope * old_offset + offset)
    return dataclasses.replace(config, episode_target=maps["target"], episode_other=maps["other"])


def recalibrated(scores: np.ndarray, is_target: np.ndarray, old: ModelConfig, new: ModelConfig) -> np.ndarray:
    """What `new` would have scored the grasps that `old` scored `scores` (same network and Platt)."""
    z = log_odds(scores)
    is_target = np.asarray(is_target, dtype=bool)
    out = np.empty_like(z)
    for mask, (s0, o0), (s1, o1) in ((is_target, old.episode_target, new.episode_target),
                                     (~is_target, old.episode_other, new.episode_other)):
        base = (z[mask] - o0) / s0  # back to the Platt log-odds, then through the new map
        out[mask] = s1 * base + o1
    return 1.0 / (1.0 + np.exp(-out))
