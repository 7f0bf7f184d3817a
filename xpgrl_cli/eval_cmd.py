"""`xpgrl eval`: play an agent on seeded scene suites and record every episode (resumable)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from xpgrl_cli.bench_cmd import parse_counts
from xpgrl_cli.options import writable_dir

THRESHOLD_AGENTS = ("fixed-threshold",)
"""Agents whose constant thresholds --tau1/--tau2/--tau2-unseen set."""


def parse_image_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480); each side between 32 and 1920 pixels."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise typer.BadParameter(f"--image-size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    if not (32 <= width <= 1920 and 32 <= height <= 1920):
        raise typer.BadParameter(f"--image-size sides must be between 32 and 1920 pixels, got {text!r}")
    return width, height


def agent_options(agent: str, checkpoint: Path | None, tau1: float | None, tau2: float | None,
                  tau2_unseen: float | None = None, untrained: bool = False) -> dict[str, Any]:
    """The agent's constructor options from the command line; a one-line error for a bad combination."""
    from agents.registry import NEEDS_CHECKPOINT, UnknownAgentError, check_name, is_available, status, train_hint, trainer

    try:
        check_name(agent)
    except UnknownAgentError as error:
        raise typer.BadParameter(str(error)) from None
    if not is_available(agent):
        raise typer.BadParameter(f"agent {agent!r} is registered but not implemented yet")
    if untrained:
        if trainer(agent) != "offpolicy":
            raise typer.BadParameter(f"--untrained is for the pixel-wise baselines (vpg, hierarchical, mpgnet), not {agent!r}")
        if checkpoint is not None:
            raise typer.BadParameter("--untrained and --checkpoint exclude each other")
        return {"untrained": True}
    if checkpoint is None and status(agent) == NEEDS_CHECKPOINT:
        raise typer.BadParameter(f"no checkpoint shipped for {agent!r}; {train_hint(agent)}")
    options: dict[str, Any] = {}
    if checkpoint is not None:
        if not checkpoint.exists():
            raise typer.BadParameter(f"--checkpoint {checkpoint} does not exist")
        options["checkpoint"] = checkpoint
    for name, value in (("tau1", tau1), ("tau2", tau2), ("tau2_unseen", tau2_unseen)):
        if value is None:
            continue
        if agent not in THRESHOLD_AGENTS:
            flag = name.replace("_", "-")
            raise typer.BadParameter(f"--{flag} is for {', '.join(THRESHOLD_AGENTS)}, not {agent!r}")
        options[name] = value
    return options


AgentOption = Annotated[str, typer.Option("--agent", help="Registered agent name (see `xpgrl agents`).")]
CheckpointOption = Annotated[Path | None, typer.Option(help="Checkpoint folder of a learned agent.")]
SuiteSeedOption = Annotated[int, typer.Option(help="Seed of the scene suite.", min=0)]
Tau1Option = Annotated[float | None, typer.Option(help="Target-grasp threshold (fixed-threshold; default 0.5).",
                                                  min=0.0, max=1.0)]
Tau2Option = Annotated[float | None, typer.Option(help="Occluder-removal threshold (fixed-threshold; default 0.5).",
                                                  min=0.0, max=1.0)]
Tau2UnseenOption = Annotated[float | None, typer.Option(
    help="Occluder-removal threshold while the target is out of sight (fixed-threshold; default: --tau2).",
    min=0.0, max=1.0)]
UntrainedOption = Annotated[bool, typer.Option(help="Baselines: freshly seeded networks instead of the trained "
                                                    "ones (what learning adds is measured against it).")]
ImageSizeOption = Annotated[str, typer.Option(help="Eye-in-hand camera WIDTHxHEIGHT (smaller is faster; "
                                                   "the paper's is 640x480).")]


def eval_command(
    agent: AgentOption,
    checkpoint: CheckpointOption = None,
    objects: Annotated[str, typer.Option(help="Comma-separated object counts.")] = "5,10,15,20",
    scenes: Annotated[int, typer.Option(help="Scenes per object count (indices 0..N-1).", min=1)] = 100,
    suite_seed: SuiteSeedOption = 0,
    workers: Annotated[int | None, typer.Option(help="Worker processes (default: the cores available).",
                                                min=1)] = None,
    out: Annotated[Path, typer.Option(help="Folder of episodes.csv and steps.csv (appended to).")] = Path("runs/eval"),
    tau1: Tau1Option = None,
    tau2: Tau2Option = None,
    tau2_unseen: Tau2UnseenOption = None,
    image_size: ImageSizeOption = "640x480",
    progress: Annotated[bool, typer.Option(help="Show a progress bar on stderr.")] = True,
    untrained: UntrainedOption = False,
) -> None:
    """Play every (object count, scene) pair, appending to OUT/episodes.csv and OUT/steps.csv.

    Episodes already in OUT (same agent, objects, scene, suite seed) are skipped: a sweep resumes.
    An OUT whose records of this agent and suite seed used other weights or options (--tau1, --tau2, ...) is refused.
    """
    counts = parse_counts(objects)
    size = parse_image_size(image_size)
    options = agent_options(agent, checkpoint, tau1, tau2, tau2_unseen, untrained)
    writable_dir(out)
    from rich.console import Console
    from rich.table import Table

    from agents.runners.evaluation import EvaluationError, evaluate
    from reports.records import RecordsError

    try:
        table = evaluate(agent, options, objects=counts, scenes=scenes, suite_seed=suite_seed, workers=workers,
                         out=out, progress=progress, image_size=size)
    except (RecordsError, EvaluationError) as error:
        raise typer.BadParameter(str(error)) from None
    view = Table("objects", "episodes", "success %", "mean motions", "efficiency", "eff., failures at limit",
                 title=f"{agent}, suite seed {suite_seed}", caption="efficiency = success % / mean motions")
    for row in table.itertuples(index=False):
        view.add_row(str(row.objects), str(row.episodes), f"{row.success_rate:.1f}", f"{row.mean_motions:.2f}",
                     f"{row.efficiency:.2f}", f"{row.efficiency_at_limit:.2f}")
    Console().print(view)
    typer.echo(f"records in {out}")
