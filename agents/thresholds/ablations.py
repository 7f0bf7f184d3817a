"""The paper's ablations of XPG-RL (section "Ablation Study"): each swaps one part of `XPGRLAgent`."""

from __future__ import annotations

from functools import partial

from agents.thresholds.wrappers import SkillEnv, ThresholdEnv
from agents.thresholds.xpgrl import XPGRLAgent


class NoPriorityGuidanceAgent(XPGRLAgent):
    """No-PG: the same network picks the primitive itself (Discrete(3)) instead of Algorithm 1's thresholds."""

    name = "xpgrl-no-pg"
    wrapper = SkillEnv
    action_kind = "discrete"


class NoNBVAgent(XPGRLAgent):
    """No-NBV: thresholds as XPG-RL, but the next-best view is never taken; nothing graspable ends the episode."""

    name = "xpgrl-no-nbv"
    wrapper = partial(ThresholdEnv, use_nbv=False)
