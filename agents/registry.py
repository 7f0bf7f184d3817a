"""Agent names -> lazy "module:Class" strings, imported only when an agent is made.

Keeping strings here (not classes) means listing agents, or `xpgrl --help`, imports no torch.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
from dataclasses import dataclass
from pathlib import Path

SHIPPED_CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"
"""Mirrors `agents.thresholds.xpgrl.SHIPPED_CHECKPOINTS` (that module imports torch): `<folder>/config.json` per shipped agent."""
CHECKPOINT_CONFIG = "config.json"
"""Mirrors `agents.common.checkpoint.CONFIG`: the file every checkpoint folder has."""

READY, NEEDS_CHECKPOINT, PLANNED = "ready", "needs checkpoint", "planned"


@dataclass(frozen=True)
class AgentEntry:
    entry_point: str
    """"module:Class" implementing the agent."""
    summary: str
    checkpoint: str | None = None
    """Folder in `SHIPPED_CHECKPOINTS` the agent loads when no checkpoint is given; None if it needs no weights."""
    trainer: str | None = None
    """How `xpgrl train` trains it: one of TRAINERS, None if it learns nothing."""


TRAINERS = {"ppo": "agents.runners.training (Stable-Baselines3 PPO)",
            "offpolicy": "agents.runners.offpolicy (pixel-wise Q-learning with replay)"}
"""Trainer names an entry may give, and where each is written."""


AGENTS: dict[str, AgentEntry] = {
    "xpgrl": AgentEntry("agents.thresholds.xpgrl:XPGRLAgent",
                        "PPO outputs thresholds (tau1, tau2); Algorithm 1 picks grasp / remove occluder / NBV",
                        checkpoint="xpgrl", trainer="ppo"),
    "xpgrl-no-pg": AgentEntry("agents.thresholds.ablations:NoPriorityGuidanceAgent",
                              "ablation: the same network picks the primitive directly (no priority guidance)",
                              checkpoint="xpgrl-no-pg", trainer="ppo"),
    "xpgrl-no-nbv": AgentEntry("agents.thresholds.ablations:NoNBVAgent",
                               "ablation: thresholds, NBV disabled; nothing feasible = failure",
                               checkpoint="xpgrl-no-nbv", trainer="ppo"),
    "vpg": AgentEntry("agents.pixelwise.vpg:TargetOrientedVPGAgent",
                      "Target-Oriented VPG: push and grasp pixel-wise Q-maps with the target mask",
                      checkpoint="vpg", trainer="offpolicy"),
    "hierarchical": AgentEntry("agents.pixelwise.hierarchical:HierarchicalAgent",
                               "Hierarchical Policy Learning (Zenkri et al. 2022): learned high level over push/grasp Q-maps",
                               checkpoint="hierarchical", trainer="offpolicy"),
    "mpgnet": AgentEntry("agents.pixelwise.mpgnet:MPGNetAgent",
                         "MPGNet (Li et al. 2024): move, push, grasp Q-maps with heuristic selection",
                         checkpoint="mpgnet", trainer="offpolicy"),
    "fixed-threshold": AgentEntry("agents.thresholds.references:FixedThresholdAgent",
                                  "Algorithm 1 with constant thresholds"),
    "random": AgentEntry("agents.thresholds.references:RandomAgent", "a random feasible primitive: the floor"),
}


TRAINABLE: tuple[str, ...] = tuple(name for name, entry in AGENTS.items() if entry.trainer is not None)
"""Agents `xpgrl train` trains."""


class UnknownAgentError(ValueError):
    """An agent name that is not registered (the message lists the names and a suggestion)."""


def check_name(name: str) -> str:
    """`name` if registered; otherwise UnknownAgentError with "did you mean" and the known names."""
    if name in AGENTS:
        return name
    close = difflib.get_close_matches(name, AGENTS, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise UnknownAgentError(f"unknown agent {name!r}; {hint}known agents: {', '.join(AGENTS)}")


def is_available(name: str) -> bool:
    """Whether the agent's module exists in this install (checked without importing it)."""
    module = AGENTS[check_name(name)].entry_point.split(":")[0]
    return importlib.util.find_spec(module) is not None


def has_shipped_checkpoint(name: str) -> bool:
    """Whether the agent needs no shipped checkpoint, or its folder is there (checked without importing torch)."""
    folder = AGENTS[check_name(name)].checkpoint
    return folder is None or (SHIPPED_CHECKPOINTS / folder / CHECKPOINT_CONFIG).is_file()


def status(name: str) -> str:
    """READY (runs as is), NEEDS_CHECKPOINT (implemented, but its shipped checkpoint is missing) or PLANNED."""
    if not is_available(name):
        return PLANNED
    return READY if has_shipped_checkpoint(name) else NEEDS_CHECKPOINT


def trainer(name: str) -> str | None:
    """The trainer of a registered agent (a key of TRAINERS), None if it learns nothing."""
    return AGENTS[check_name(name)].trainer


def train_hint(name: str) -> str:
    """How to get a checkpoint for an agent without a shipped one, and how to pass it."""
    steps = 10000 if trainer(name) == "ppo" else 1500
    return (f"train one with `xpgrl train --agent {name} --steps {steps} --seed 0` and pass "
            f"--checkpoint runs/{name}-seed0/final")


def agent_class(name: str) -> type:
    """Import and return the agent's class."""
    module, cls = AGENTS[check_name(name)].entry_point.split(":")
    if not is_available(name):
        raise UnknownAgentError(f"agent {name!r} is registered but not implemented yet")
    return getattr(importlib.import_module(module), cls)


def make_agent(name: str, **options: object) -> object:
    """Build a registered agent; `options` are its constructor's (checkpoint, seed, thresholds, ...)."""
    return agent_class(name)(**options)
