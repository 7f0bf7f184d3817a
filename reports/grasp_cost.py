"""What a failed target grasp costs: tables of forked episodes (`scripts/failed_grasp_cost.py`).

A fork is one decision where the target had a grasp candidate, played on from the same state two ways:
A tried the best target grasp, B moved the camera to the next-best view; both then played
`fixed-threshold` to the end. B - A > 0 is where deferring the grasp pays. Forks of one episode share
its scene and are not independent, so the interval of the difference resamples scenes with their forks.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

Q_EDGES = (0.0, 0.5, 0.7, 0.9, np.inf)
Q_LABELS = ("<0.5", "0.5-0.7", "0.7-0.9", ">=0.9")
MOTION_EDGES = (1, 2, 5, 10, 11)
MOTION_LABELS = ("1", "2-4", "5-9", "10")
"""Bins of the forked motion; at the last one (10) a camera move can no longer be followed by a grasp."""
SCENE_KEY = ["suite_seed", "objects", "scene"]
SUBSETS = {"all forks": None, "A's grasp failed": "failed"}
"""Row subsets of the table: every fork, and the forks whose branch A grasp did not lift the target."""


def q_bin(q_target: pd.Series) -> pd.Series:
    """The Q_target bin of each fork (left-closed: 0.5 is in 0.5-0.7)."""
    return pd.cut(q_target, Q_EDGES, right=False, labels=Q_LABELS)


def motion_bin(motion: pd.Series) -> pd.Series:
    """The bin of each fork's motion index (1-based)."""
    return pd.cut(motion, MOTION_EDGES, right=False, labels=MOTION_LABELS)


def paired_difference(forks: pd.DataFrame, resamples: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """Mean of B's minus A's success in points, and its percentile 95 % interval (scenes resampled, seeded)."""
    diff = 100.0 * (forks.b_success.to_numpy(float) - forks.a_success.to_numpy(float))
    if diff.size == 0:
        return float("nan"), float("nan"), float("nan")
    scene = forks.groupby(SCENE_KEY, sort=False).ngroup().to_numpy()
    sums, sizes = np.bincount(scene, weights=diff), np.bincount(scene)
    draws = np.random.default_rng(seed).integers(0, sums.size, (resamples, sums.size))
    means = sums[draws].sum(axis=1) / sizes[draws].sum(axis=1)  # a fork-weighted mean per resample
    low, high = np.quantile(means, [0.025, 0.975])
    return float(diff.mean()), float(low), float(high)


def cost_row(forks: pd.DataFrame, resamples: int = 2000, seed: int = 0) -> dict[str, float]:
    """Counts, success of A and B (%), B - A with its interval, and mean motions of each side's successes."""
    a, b = forks.a_success.astype(bool), forks.b_success.astype(bool)
    difference, low, high = paired_difference(forks, resamples, seed)
    return {
        "forks": len(forks), "scenes": int(forks.groupby(SCENE_KEY).ngroups),
        "a_success": 100.0 * a.mean(), "b_success": 100.0 * b.mean(),
        "b_minus_a": difference, "low": low, "high": high,
        "only_a": int((a & ~b).sum()), "only_b": int((b & ~a).sum()),
        "a_motions": float(forks.a_motions[a].mean()), "b_motions": float(forks.b_motions[b].mean()),
    }


def cost_table(forks: pd.DataFrame, resamples: int = 2000, seed: int = 0) -> pd.DataFrame:
    """`cost_row` for every fork and for A's failures, overall, per Q_target bin, object count and motion bin.

    Columns: subset, by, group, then `cost_row`'s. Empty groups are left out.
    """
    rows = []
    for subset, rule in SUBSETS.items():
        chosen = forks[~forks.a_lifted_target.astype(bool)] if rule == "failed" else forks
        if chosen.empty:
            continue
        rows.append({"subset": subset, "by": "all", "group": "all"} | cost_row(chosen, resamples, seed))
        groupings = (("q_target", q_bin(chosen.q_target)), ("objects", chosen.objects), ("motion", motion_bin(chosen.motion)))
        for by, keys in groupings:
            for group, part in chosen.groupby(keys, observed=True, sort=True):
                rows.append({"subset": subset, "by": by, "group": str(group)} | cost_row(part, resamples, seed))
    return pd.DataFrame(rows)
