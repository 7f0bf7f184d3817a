"""`xpgrl train`: train XPG-RL or one of its ablations with the paper's PPO settings, resumably."""

from __future__ import annotations

import shlex
from pathlib import Path
from typing import Annotated

import typer

from xpgrl_cli.bench_cmd import DEFAULT_COUNTS, parse_counts
from xpgrl_cli.options import ObjectsDirOption, checked_objects_dir, writable_dir

TRAINABLE = ("xpgrl", "xpgrl-no-pg", "xpgrl-no-nbv")  # mirrors agents.runners.training.TRAINABLE without importing torch


def train(
    agent: Annotated[str, typer.Option(help=f"Agent to train: {', '.join(TRAINABLE)}.")],
    steps: Annotated[int, typer.Option(help="Environment steps in total (the paper: 10000); at least one "
                                            "64-step rollout.", min=64)] = 10_000,
    seed: Annotated[int, typer.Option(help="Seed of the network, PPO and the training scenes.", min=0)] = 0,
    out: Annotated[Path | None, typer.Option(help="Run folder (default runs/<agent>-seed<seed>); re-run the "
                                                  "same command to resume it.")] = None,
    objects: Annotated[str, typer.Option(help="Comma-separated object counts, one drawn per episode.")] = DEFAULT_COUNTS,
    envs: Annotated[int | None, typer.Option(help="Parallel envs, a divisor of the 64-step rollout (default: "
                                                  "one per core, at most 2).", min=1)] = None,
    checkpoint_every: Annotated[int, typer.Option(help="Steps between periodic checkpoints.", min=64)] = 1024,
    objects_dir: ObjectsDirOption = None,
) -> None:
    """Train into a run folder: logs, periodic checkpoints, and final/ (the checkpoint to ship or evaluate).

    An interrupted run keeps its checkpoints and continues from the latest when the same command is run
    again; a new run that fails before its first checkpoint leaves no folder behind.
    """
    from agents.registry import UnknownAgentError, check_name

    try:
        check_name(agent)
    except UnknownAgentError as error:
        raise typer.BadParameter(str(error)) from None
    if agent not in TRAINABLE:
        raise typer.BadParameter(f"agent {agent!r} is not trained by this command; trainable agents: {', '.join(TRAINABLE)}")
    counts = parse_counts(objects)
    out = out if out is not None else Path("runs") / f"{agent}-seed{seed}"
    writable_dir(out)
    checked_objects_dir(objects_dir)
    command = shlex.join(["xpgrl", "train", "--agent", agent, "--steps", str(steps), "--seed", str(seed), "--out", str(out),
                          "--objects", ",".join(map(str, counts)), "--checkpoint-every", str(checkpoint_every),
                          *(["--envs", str(envs)] if envs is not None else []),
                          *(["--objects-dir", str(objects_dir)] if objects_dir is not None else [])])

    from agents.common.checkpoint import CheckpointError
    from agents.runners.training import TrainingError
    from agents.runners.training import train as run_training

    try:
        result = run_training(agent, steps, seed, out, num_objects=counts, n_envs=envs,
                              checkpoint_every=checkpoint_every, progress=True, command=command,
                              env_options={"objects_dir": str(objects_dir)} if objects_dir is not None else None)
    except (TrainingError, CheckpointError) as error:
        raise typer.BadParameter(str(error)) from None
    except KeyboardInterrupt:
        typer.echo(f"interrupted; run the same command again to resume {out} from its latest checkpoint", err=True)
        raise typer.Abort() from None
    if result.steps_done == result.resumed_from:
        typer.echo(f"{out} already holds {result.steps_done} steps of {agent}; nothing to train")
    else:
        begun = f", resumed from step {result.resumed_from}" if result.resumed_from else ""
        typer.echo(f"trained {agent} to {result.steps_done} steps{begun} in {result.wall_time_s:.0f} s "
                   f"({result.seconds_per_step:.2f} s/step)")
    typer.echo(f"final checkpoint: {result.final} (ship it: cp {result.final}/*.json {result.final}/*.safetensors "
               f"agents/checkpoints/{agent}/)")
