"""The grid search of constant thresholds for `fixed-threshold`: one records folder per (tau1, tau2).

The winner is the setting with the highest mean `efficiency_at_limit` over the object counts (every
failure counted at the motion limit, so a setting cannot win by failing fast), ties broken by mean
success rate. Its thresholds become `FixedThresholdAgent`'s defaults: what "XPG-RL beats
fixed-threshold" is measured against. `write_grid` lays a searched grid out as a results page (`grid.md`,
`grid.png`) beside its `grid.csv`, with the winner's paired margin over every other setting.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from agents.runners.records import load_episodes
from reports.compare import PAIR_KEY
from reports.final_table import per_scene
from reports.metrics import BOOTSTRAP_RESAMPLES, efficiency, metrics

SETTING_FOLDER = re.compile(r"tau1=(?P<tau1>[0-9.e+-]+)_tau2=(?P<tau2>[0-9.e+-]+)")
"""A setting's folder name, as `setting_folder` writes it."""
MARGIN_COLUMNS = ("tau1", "tau2", "scenes", "margin", "margin_low", "margin_high")


class GridError(ValueError):
    """A folder that holds no searched grid, or settings played on different scenes."""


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


def discover_grid(out: Path) -> dict[tuple[float, float], pd.DataFrame]:
    """The episodes of every setting folder under `out` that has an episodes.csv (GridError if there is none)."""
    settings = {}
    for folder in sorted(out.iterdir()) if out.is_dir() else ():
        found = SETTING_FOLDER.fullmatch(folder.name)
        if found and (folder / "episodes.csv").is_file():
            settings[(float(found["tau1"]), float(found["tau2"]))] = load_episodes(folder / "episodes.csv")
    if not settings:
        raise GridError(f"{out} holds no grid setting (tau1=X_tau2=Y/episodes.csv): run `xpgrl tune thresholds` first")
    return settings


def winner_margins(settings: dict[tuple[float, float], pd.DataFrame], winner: tuple[float, float],
                   resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> pd.DataFrame:
    """MARGIN_COLUMNS per other setting: the winner's mean efficiency at the limit (over the object counts) minus
    the setting's, with a 95 % interval from a seeded bootstrap of the scenes both played, paired and resampled
    within each object count, so the interval shows whether the grid can tell the two apart."""
    rng = np.random.default_rng(seed)
    best = per_scene([settings[winner]])
    rows = []
    for key, episodes in settings.items():
        if key == winner:
            continue
        both = best.merge(per_scene([episodes]), on=list(PAIR_KEY), suffixes=("_a", "_b"), validate="one_to_one")
        if both.empty:
            raise GridError(f"tau1={key[0]:g} tau2={key[1]:g} shares no scene with the winner")
        point, draws = [], []
        for _, group in both.groupby("objects", sort=True):
            sa, sb = group.success_a.to_numpy(), group.success_b.to_numpy()
            ma, mb = group.motions_at_limit_a.to_numpy(), group.motions_at_limit_b.to_numpy()
            point.append(efficiency(sa, ma) - efficiency(sb, mb))
            index = rng.integers(0, len(group), (resamples, len(group)))
            draws.append(efficiency(sa[index], ma[index]) - efficiency(sb[index], mb[index]))
        spread = np.mean(draws, axis=0)
        rows.append({"tau1": key[0], "tau2": key[1], "scenes": len(both), "margin": float(np.mean(point)),
                     "margin_low": float(np.percentile(spread, 2.5)), "margin_high": float(np.percentile(spread, 97.5))})
    return pd.DataFrame(rows, columns=list(MARGIN_COLUMNS))


def grid_page(table: pd.DataFrame, margins: pd.DataFrame, episodes: pd.DataFrame, command: str) -> str:
    """The Markdown of a searched grid: where its records come from, the winner, and the ranked table."""
    from reports.report import results_header

    counts = sorted(int(c.removeprefix("success_")) for c in table.columns if c.startswith("success_"))
    winner = table.iloc[0]
    per_setting = episodes.groupby(["tau1", "tau2"]).size()

    def listed(column: str) -> str:
        return ", ".join(sorted(episodes[column].fillna("").astype(str).unique())) if column in episodes else "unknown"

    each = f"{per_setting.min()}" if per_setting.min() == per_setting.max() else f"{per_setting.min()}-{per_setting.max()}"
    lines = ["# fixed-threshold's constant thresholds, grid-searched", "", *results_header(episodes, command)[:-1],
             f"- **Suite seed**: {listed('suite_seed')}; **sensing**: {listed('sensing')}; **object counts**: "
             f"{', '.join(map(str, counts))}; {len(table)} settings, {len(episodes)} episodes ({each} a setting).", "",
             f"**Winner: tau1 = {winner.tau1:g}, tau2 = {winner.tau2:g}**: mean efficiency at the motion limit "
             f"{winner.mean_efficiency_at_limit:.2f}, mean success {winner.mean_success:.1f} %. The rule "
             "(`reports.threshold_grid.ranking_key`): the highest mean efficiency at the motion limit over the object "
             "counts (every failure counted at the limit, so failing fast cannot win), ties broken by mean success.",
             "", "The margin is the winner's mean efficiency at the limit minus the setting's, paired over the scenes "
             "both played, with a 95 % bootstrap interval (scenes resampled within each object count): an interval "
             "that holds 0 means the grid cannot tell the two settings apart.", "", "![grid](grid.png)", "",
             "| rank | tau1 | tau2 | " + " | ".join(f"success % at {c}" for c in counts) + " | "
             + " | ".join(f"eff. at limit, {c}" for c in counts) + " | mean success % | mean eff. at limit "
             "| margin [95 %] |", "| --- " * (6 + 2 * len(counts)) + "|"]
    margin = margins.set_index(["tau1", "tau2"])
    for rank, row in enumerate(table.itertuples(index=False), start=1):
        key = (row.tau1, row.tau2)
        gap = "winner" if rank == 1 else (f"{margin.at[key, 'margin']:+.2f} [{margin.at[key, 'margin_low']:+.2f}, "
                                         f"{margin.at[key, 'margin_high']:+.2f}]")
        values = row._asdict()
        lines.append(f"| {rank} | {row.tau1:g} | {row.tau2:g} | "
                     + " | ".join(f"{values[f'success_{c}']:.0f}" for c in counts) + " | "
                     + " | ".join(f"{values[f'eff_limit_{c}']:.2f}" for c in counts)
                     + f" | {row.mean_success:.1f} | {row.mean_efficiency_at_limit:.2f} | {gap} |")
    return "\n".join(lines) + "\n"


def write_grid(out: Path, settings: dict[tuple[float, float], pd.DataFrame], command: str) -> pd.DataFrame:
    """Rank `settings`, write `out`/grid.csv, grid.md and grid.png (and .pdf), and return the ranked table."""
    from reports.plots import grid_figure, save

    table = grid_table(settings)
    winner = (float(table.iloc[0].tau1), float(table.iloc[0].tau2))
    episodes = pd.concat([frame.assign(tau1=key[0], tau2=key[1]) for key, frame in settings.items()], ignore_index=True)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "grid.csv", index=False)
    (out / "grid.md").write_text(grid_page(table, winner_margins(settings, winner), episodes, command))
    save(grid_figure(table), out / "grid")
    return table


def search(tau1s: Sequence[float], tau2s: Sequence[float], objects: Sequence[int], scenes: int, suite_seed: int,
           scorer: str, out: Path, workers: int | None = None,
           on_setting: Callable[[float, float], None] = lambda tau1, tau2: None, sensing: str | None = None,
           command: str = "") -> pd.DataFrame:
    """Evaluate `fixed-threshold` at every (tau1, tau2) into its own folder under `out` (resumably: each folder
    plays only what it lacks), write the grid's page there (`write_grid`; `command` is the one that ran the
    search) and return the ranked table (the winner first).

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
    return write_grid(out, load_grid(out, list(tau1s), list(tau2s)), command)
