"""The paper's three metrics, defined once: task success rate, average motion number, task efficiency.

Paper, section Experiments: an episode succeeds if the target is lifted 15 cm within 10 motions; the
average motion number is the mean number of motions per episode; efficiency is the success rate (%)
divided by the average motion number.

Which motions a failed episode counts, the paper's own tables settle: Target-Oriented VPG succeeds in
15 % of the 20-object episodes with 8.01 motions on average, and No NBV in 51 % with 3.93. Counting
every failure at the 10-motion limit would give at least 8.5 and 4.9. So a failure counts the motions
it took, and `efficiency` is that definition.

It makes quitting cheap: an agent that ends hopeless episodes after one or two motions (the No-NBV
ablation, when neither score clears its threshold) lowers its mean motions by failing sooner.
`efficiency_at_limit` counts every failure at the motion limit instead, so an early failure costs as
much as a late one; report it beside `efficiency` whenever agents can end episodes early.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from perception.task import MOTION_LIMIT


def efficiency(success: np.ndarray, motions: np.ndarray) -> np.ndarray:
    """Success % over mean motions, along the last axis (arrays of 0/1 and motion counts)."""
    return 100.0 * np.mean(success, axis=-1) / np.mean(motions, axis=-1)


def motions_at_limit(success: np.ndarray, motions: np.ndarray, limit: int = MOTION_LIMIT) -> np.ndarray:
    """Motions with every failed episode counted at `limit`."""
    return np.where(np.asarray(success, dtype=bool), motions, limit)


def metrics(episodes: pd.DataFrame, by: Sequence[str] = ("agent", "objects"),
            limit: int = MOTION_LIMIT) -> pd.DataFrame:
    """Per group of `by`: episodes, success_rate (%), mean_motions, efficiency, efficiency_at_limit."""
    frame = episodes.assign(success=episodes.success.astype(float),
                            motions_at_limit=motions_at_limit(episodes.success, episodes.motions, limit))
    table = frame.groupby(list(by)).agg(episodes=("success", "size"), success_rate=("success", "mean"),
                                        mean_motions=("motions", "mean"),
                                        mean_motions_at_limit=("motions_at_limit", "mean"))
    table["success_rate"] *= 100.0
    table["efficiency"] = table.success_rate / table.mean_motions
    table["efficiency_at_limit"] = table.success_rate / table.mean_motions_at_limit
    return table.drop(columns="mean_motions_at_limit").reset_index()
