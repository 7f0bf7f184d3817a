"""Paired comparison of two agents on the same recorded scenes: efficiency, a bootstrap interval, where motions went.

Episodes are paired on (suite seed, objects, scene), the scene itself: two suites in one file are two sets
of scenes, and only scenes both agents recorded are compared. Per object count: each agent's efficiency
(success % / mean motions, `reports.metrics`), a 95 % paired-bootstrap interval of the difference A - B
(pairs resampled together, so scene difficulty cancels) and the share of pairs in which both episodes went
the same (success and motions): with many identical episodes, a difference rests on the few that differ.
`at_limit` compares `efficiency_at_limit` instead. `breakdown` says where the motions went: the scenes both
agents solved, those only one solved and those both failed, with each agent's mean motions on them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from reports.metrics import efficiency, motions_at_limit

PAIR_KEY: tuple[str, ...] = ("suite_seed", "objects", "scene")
"""What makes two episodes the same scene."""

OUTCOMES = (("both solved", True, True), ("only A solved", True, False), ("only B solved", False, True),
            ("both failed", False, False))


class CompareError(ValueError):
    """Nothing to compare (an agent missing from its file, no scene recorded for both); one line."""


def agent_episodes(episodes: pd.DataFrame, agent: str, source: str = "the records") -> pd.DataFrame:
    """The rows of `agent`; CompareError naming the agents there if it has none."""
    chosen = episodes[episodes.agent == agent]
    if chosen.empty:
        known = ", ".join(sorted(episodes.agent.unique())) or "none"
        raise CompareError(f"no episodes of {agent!r} in {source} (agents: {known})")
    return chosen


def pair(a: pd.DataFrame, b: pd.DataFrame) -> pd.DataFrame:
    """One row per scene both recorded: PAIR_KEY, success_a, motions_a, success_b, motions_b (sorted by key)."""
    columns = [*PAIR_KEY, "success", "motions"]
    pairs = a[columns].merge(b[columns], on=list(PAIR_KEY), suffixes=("_a", "_b"), validate="one_to_one")
    if pairs.empty:
        raise CompareError("the two sides share no scene (suite seed, objects, scene)")
    return pairs.sort_values(list(PAIR_KEY), ignore_index=True)


def _arrays(group: pd.DataFrame, at_limit: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    xs, ys = group.success_a.to_numpy(float), group.success_b.to_numpy(float)
    xm, ym = group.motions_a.to_numpy(float), group.motions_b.to_numpy(float)
    if at_limit:
        xm, ym = motions_at_limit(xs, xm).astype(float), motions_at_limit(ys, ym).astype(float)
    return xs, xm, ys, ym


def compare(pairs: pd.DataFrame, resamples: int = 2000, seed: int = 0, at_limit: bool = False) -> pd.DataFrame:
    """Per object count: suites, scenes, efficiency_a, efficiency_b, difference, low, high (95 %), same (share)."""
    rng = np.random.default_rng(seed)
    rows = []
    for objects, group in pairs.groupby("objects", sort=True):
        same = float(np.mean((group.success_a == group.success_b) & (group.motions_a == group.motions_b)))
        xs, xm, ys, ym = _arrays(group, at_limit)
        draws = rng.integers(0, len(group), (resamples, len(group)))
        diffs = efficiency(xs[draws], xm[draws]) - efficiency(ys[draws], ym[draws])
        low, high = np.percentile(diffs, [2.5, 97.5])
        ea, eb = float(efficiency(xs, xm)), float(efficiency(ys, ym))
        rows.append({"objects": int(objects), "suites": ",".join(map(str, sorted(group.suite_seed.unique()))),
                     "scenes": len(group), "efficiency_a": ea, "efficiency_b": eb, "difference": ea - eb,
                     "low": float(low), "high": float(high), "same": same})
    return pd.DataFrame(rows)


def breakdown(pairs: pd.DataFrame, at_limit: bool = False) -> pd.DataFrame:
    """Per object count and OUTCOMES group: scenes, motions_a, motions_b (means; NaN where a group is empty)."""
    rows = []
    for objects, group in pairs.groupby("objects", sort=True):
        xs, xm, ys, ym = _arrays(group, at_limit)
        for label, a_won, b_won in OUTCOMES:
            chosen = (xs.astype(bool) == a_won) & (ys.astype(bool) == b_won)
            n = int(chosen.sum())
            rows.append({"objects": int(objects), "outcome": label, "scenes": n,
                         "motions_a": float(xm[chosen].mean()) if n else np.nan,
                         "motions_b": float(ym[chosen].mean()) if n else np.nan})
    return pd.DataFrame(rows)
