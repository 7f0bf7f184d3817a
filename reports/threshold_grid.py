"""The grid search of constant thresholds for `fixed-threshold`: one records folder per (tau1, tau2).

The winner is the setting with the highest mean `efficiency_at_limit` over the object counts (every
failure counted at the motion limit, so a setting cannot win by failing fast), ties broken by mean
success rate. Its thresholds become `FixedThresholdAgent`'s defaults: what "XPG-RL beats
fixed-threshold" is measured against.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from agents.runners.records import load_episodes
from reports.metrics import metrics


def setting_folder(out: Path, tau1: float, tau2: float) -> Path:
    return out / f"tau1={tau1:g}_tau2={tau2:g}"


def ranking_key(per_count: pd.DataFrame) -> tuple[float, float]:
    """The rule's key for one setting's per-count metrics: mean efficiency at the limit, then mean success."""
    return float(per_count.efficiency_at_limit.mean()), float(per_count.success_rate.mean())


def grid_table(settings: dict[tuple[float, float], pd.DataFrame]) -> pd.DataFrame:
    """Per (tau1, tau2): per-count efficiency at the limit and success, their means, ranked best first."""
    rows = []
    for (tau1, tau2), episodes in settings.items():
        per_count = metrics(episodes, by=("objects",))
        row: dict[str, float] = {"tau1": tau1, "tau2": tau2, "episodes": int(per_count.episodes.sum())}
        for r in per_count.itertuples():
            row[f"success_{r.objects}"] = r.success_rate
            row[f"eff_limit_{r.objects}"] = r.efficiency_at_limit
        efficiency_at_limit, row["mean_success"] = ranking_key(per_count)
        row["mean_efficiency"] = float(per_count.efficiency.mean())
        row["mean_efficiency_at_limit"] = efficiency_at_limit
        rows.append(row)
    table = pd.DataFrame(rows)
    return table.sort_values(["mean_efficiency_at_limit", "mean_success"], ascending=False, kind="stable").reset_index(drop=True)


def load_grid(out: Path, tau1s: list[float], tau2s: list[float]) -> dict[tuple[float, float], pd.DataFrame]:
    """The episodes of every setting of the grid under `out` (FileNotFoundError naming a missing one)."""
    settings = {}
    for tau1 in tau1s:
        for tau2 in tau2s:
            path = setting_folder(out, tau1, tau2) / "episodes.csv"
            if not path.is_file():
                raise FileNotFoundError(f"{path} is missing: run the grid search first")
            settings[(tau1, tau2)] = load_episodes(path)
    return settings


def search(tau1s: Sequence[float], tau2s: Sequence[float], objects: Sequence[int], scenes: int, suite_seed: int,
           scorer: str, out: Path, workers: int | None = None,
           on_setting: Callable[[float, float], None] = lambda tau1, tau2: None, sensing: str | None = None) -> pd.DataFrame:
    """Evaluate `fixed-threshold` at every (tau1, tau2) into its own folder under `out` (resumably: each folder
    plays only what it lacks), write `out/grid.csv` and return the ranked table (the winner first).

    `scorer` is passed to the agent only when it is not the package default (`perception.grasps.DEFAULT_SCORER`),
    so a default search records the agent's default options. `sensing` is the envs' preset (None: the default).
    """
    from agents.runners.evaluation import evaluate
    from perception.grasp_scoring import DEFAULT_SCORER

    options = {} if scorer == DEFAULT_SCORER else {"scorer": scorer}
    for tau1 in tau1s:
        for tau2 in tau2s:
            on_setting(tau1, tau2)
            evaluate("fixed-threshold", {"tau1": tau1, "tau2": tau2, **options}, objects=tuple(objects), scenes=scenes,
                     suite_seed=suite_seed, workers=workers, out=setting_folder(out, tau1, tau2), progress=False,
                     **({} if sensing is None else {"sensing": sensing}))
    table = grid_table(load_grid(out, list(tau1s), list(tau2s)))
    table.to_csv(out / "grid.csv", index=False)
    return table
