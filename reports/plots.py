"""The report's figures: relative efficiency vs object count (the paper's figure), and decision statistics.

Every function takes tidy frames and returns a matplotlib Figure (one line per method row, labelled
with the row's label); `save` writes it as PNG and PDF. The Agg backend is used: nothing opens a window.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from agents.registry import display_name  # noqa: E402
from reports.metrics import REFERENCE  # noqa: E402

COLOURS = {"vpg": "#7f7f7f", "hierarchical": "#9467bd", "mpgnet": "#2ca02c", "xpgrl": "#d62728",
           "xpgrl-no-pg": "#ff7f0e", "xpgrl-no-nbv": "#1f77b4", "fixed-threshold": "#8c564b", "random": "#bcbd22"}
PRIMITIVES = ("grasp", "remove", "push", "move_camera", "infeasible")
BRANCHES = ("grasp_target", "remove_occluder", "next_best_view")
REWARD_INFEASIBLE = -100.0
"""Mirrors `envs.mechanical_search_env.REWARD_INFEASIBLE` (that module imports PyBullet): marks an infeasible motion."""
PAPER_ALPHA = 0.3


def save(figure: Figure, stem: Path) -> list[Path]:
    """Write `stem`.png (150 dpi) and `stem`.pdf; returns both paths."""
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for path in paths:
        figure.savefig(path, dpi=150, bbox_inches="tight", metadata={"CreationDate": None} if path.suffix == ".pdf" else None)
    plt.close(figure)
    return paths


def efficiency_figure(cells: pd.DataFrame, paper: pd.DataFrame) -> Figure:
    """Relative efficiency (over vpg), efficiency, and efficiency at the limit vs object count. Ours as solid
    lines labelled by method row, the paper's (first two panels) as faint dotted markers labelled "paper: <method>".

    `cells`: method, agent, objects, efficiency, relative_efficiency; `paper`: agent, objects, efficiency,
    relative_efficiency.
    """
    figure, (relative, absolute, at_limit) = plt.subplots(1, 3, figsize=(14, 4))
    for axis, column in ((relative, "relative_efficiency"), (absolute, "efficiency"), (at_limit, "efficiency_at_limit")):
        theirs = paper.groupby("agent", sort=False) if column in paper else []  # the paper has no efficiency at limit
        for agent, mine in theirs:
            axis.plot(mine.objects, mine[column], linestyle=":", marker="o", alpha=PAPER_ALPHA, color=colour(agent),
                      label=f"paper: {display_name(agent)}")
        for label, mine in cells.groupby("method", sort=False):
            mine = mine.sort_values("objects")
            if mine[column].notna().any():
                axis.plot(mine.objects, mine[column], marker="s", color=colour(mine.agent.iloc[0]), label=label)
        axis.set_xlabel("objects")
        axis.set_xticks(sorted(set(paper.objects) | set(cells.objects)))
        axis.grid(alpha=0.3)
    relative.set_ylabel(f"relative efficiency (efficiency / {display_name(REFERENCE)}'s)")
    absolute.set_ylabel("efficiency (success % / mean motions)")
    if not cells.relative_efficiency.notna().any():
        relative.text(0.5, 0.97, f"no {REFERENCE} episodes: our relative efficiency is undefined", ha="center",
                      va="top", transform=relative.transAxes, fontsize=8)
    relative.set_title("relative efficiency (paper's figure)")
    absolute.set_title("efficiency")
    at_limit.set_ylabel("efficiency, failures at the 10-motion limit")
    at_limit.set_title("efficiency at limit (ours only)")
    legend(figure, [absolute])
    return figure


def primitive_figure(steps: pd.DataFrame) -> Figure:
    """Per method row: the share of motions of each primitive (infeasible ones apart), per object count."""
    kind = steps.action.where(steps.reward != REWARD_INFEASIBLE, "infeasible")
    return _stacked(steps.assign(kind=kind), "kind", PRIMITIVES, "share of motions")


def branch_figure(steps: pd.DataFrame) -> Figure:
    """Per threshold method row: how often each branch of Algorithm 1 fired, per object count."""
    chosen = steps[steps.branch.isin(BRANCHES)]
    return _stacked(chosen, "branch", BRANCHES, "share of decisions")


def action_success_figure(steps: pd.DataFrame) -> Figure:
    """Per primitive: the share of executed (feasible) motions that succeeded, vs object count, per method row."""
    feasible = steps[steps.reward != REWARD_INFEASIBLE]
    figure, axes = plt.subplots(1, 4, figsize=(14, 3.4), sharey=True)
    for axis, primitive in zip(axes, PRIMITIVES[:4]):
        chosen = feasible[feasible.action == primitive]
        for label, mine in chosen.groupby("method", sort=False):
            rate = mine.groupby("objects").action_succeeded.mean()
            axis.plot(rate.index, rate.to_numpy(), marker="o", color=colour(mine.agent.iloc[0]), label=label)
        if chosen.empty:
            axis.text(0.5, 0.5, f"no {primitive} motions", ha="center", va="center", transform=axis.transAxes)
        axis.set_xticks(sorted(feasible.objects.unique()))
        axis.set_title(primitive)
        axis.set_xlabel("objects")
        axis.set_ylim(-0.05, 1.05)
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("share that succeeded")
    legend(figure, axes)
    return figure


def threshold_figure(steps: pd.DataFrame, episodes: pd.DataFrame) -> Figure:
    """tau1 and tau2 (median and interquartile band) vs object count (all decisions) and vs the target's
    visible fraction in the first view (first decisions), per threshold method row."""
    decided = steps.dropna(subset=["tau1", "tau2"])
    first = decided[decided.step == 1].merge(
        episodes[["agent", "objects", "scene", "suite_seed", "method", "target_visible_fraction"]],
        on=["agent", "objects", "scene", "suite_seed", "method"])
    first = first.assign(visibility=pd.cut(first.target_visible_fraction, [-0.01, 0.2, 0.4, 0.6, 0.9, 1.0]).map(
        lambda interval: round(interval.right, 1)).astype(float))
    figure, axes = plt.subplots(2, 2, figsize=(10, 6), sharey=True)
    for row, tau in enumerate(("tau1", "tau2")):
        panels = ((decided, "objects", "objects (all decisions)"),
                  (first, "visibility", "target visible in the first view (bin's upper edge; first decisions)"))
        for col, (frame, x, xlabel) in enumerate(panels):
            axis = axes[row, col]
            for label, mine in frame.groupby("method", sort=False):
                quartiles = mine.groupby(x)[tau].quantile([0.25, 0.5, 0.75]).unstack()
                shade = colour(mine.agent.iloc[0])
                axis.plot(quartiles.index, quartiles[0.5], marker="o", color=shade, label=label)
                axis.fill_between(quartiles.index, quartiles[0.25], quartiles[0.75], color=shade, alpha=0.15)
            if x == "objects":
                axis.set_xticks(sorted(frame.objects.unique()))
            axis.set_xlabel(xlabel)
            axis.set_ylabel(tau)
            axis.grid(alpha=0.3)
    legend(figure, axes.ravel())
    return figure


def grid_figure(table: pd.DataFrame) -> Figure:
    """A threshold grid's mean efficiency at the motion limit over (tau1, tau2), each cell labelled, the winner
    (the table's first row) framed."""
    wide = table.pivot(index="tau2", columns="tau1", values="mean_efficiency_at_limit").sort_index(ascending=False)
    figure, axes = plt.subplots(figsize=(1.1 * len(wide.columns) + 2.5, 0.8 * len(wide.index) + 1.5))
    image = axes.imshow(wide.to_numpy(), cmap="viridis", aspect="auto")
    axes.set_xticks(range(len(wide.columns)), [f"{v:g}" for v in wide.columns])
    axes.set_yticks(range(len(wide.index)), [f"{v:g}" for v in wide.index])
    axes.set_xlabel("tau1 (target grasp)")
    axes.set_ylabel("tau2 (occluder removal)")
    middle = np.nanmean(wide.to_numpy())
    for (row, column), value in np.ndenumerate(wide.to_numpy()):
        if not np.isnan(value):
            axes.text(column, row, f"{value:.1f}", ha="center", va="center", color="black" if value > middle else "white")
    best = table.iloc[0]
    row, column = list(wide.index).index(best.tau2), list(wide.columns).index(best.tau1)
    axes.add_patch(plt.Rectangle((column - 0.5, row - 0.5), 1, 1, fill=False, edgecolor="#d62728", linewidth=2.5))
    figure.colorbar(image, ax=axes, label="mean efficiency at the motion limit")
    axes.set_title("fixed-threshold grid (winner framed)")
    return figure


def _stacked(frame: pd.DataFrame, column: str, categories: tuple[str, ...], ylabel: str) -> Figure:
    methods = list(dict.fromkeys(frame.method))
    columns = min(4, max(1, len(methods)))
    rows = int(np.ceil(max(1, len(methods)) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(3.4 * columns, 3 * rows), squeeze=False, sharey=True)
    colours = plt.get_cmap("tab10")
    for axis, label in zip(axes.ravel(), methods):
        shares = pd.crosstab(frame.objects[frame.method == label], frame[column][frame.method == label], normalize="index")
        bottom = np.zeros(len(shares))
        for k, category in enumerate(categories):
            values = shares[category].to_numpy() if category in shares else np.zeros(len(shares))
            axis.bar([str(n) for n in shares.index], values, bottom=bottom, color=colours(k), label=category)
            bottom += values
        axis.set_title(label, fontsize=9)
        axis.set_xlabel("objects")
    for axis in axes.ravel()[len(methods):]:
        axis.axis("off")
    for axis in axes[:, 0]:
        axis.set_ylabel(ylabel)
    if not methods:
        axes[0, 0].text(0.5, 0.5, "no decisions recorded", ha="center", va="center", transform=axes[0, 0].transAxes)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours(k)) for k in range(len(categories))]
    figure.legend(handles, categories, loc="upper center", ncol=len(categories), frameon=False, bbox_to_anchor=(0.5, 0.0))
    figure.tight_layout()
    return figure


def legend(figure: Figure, axes) -> None:
    """One legend under the figure with each label once."""
    handles: dict[str, object] = {}
    for axis in axes:
        for handle, label in zip(*axis.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    if handles:
        figure.legend(list(handles.values()), list(handles), loc="upper center", ncol=min(4, len(handles)), frameon=False,
                      fontsize=8, bbox_to_anchor=(0.5, 0.0))
    figure.tight_layout()


def colour(agent: str) -> str:
    """The plotting colour of an agent (one per registry name, a shared one for others)."""
    return COLOURS.get(agent, "#17becf")
