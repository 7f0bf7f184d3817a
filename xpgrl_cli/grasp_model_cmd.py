"""`xpgrl grasp-model collect|fit`: the learned grasp scorer's self-supervised data, and fitting it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from xpgrl_cli.bench_cmd import parse_counts
from xpgrl_cli.options import writable_dir

app = typer.Typer(no_args_is_help=True, help="Learned grasp scorer: collect simulated grasp outcomes, fit the model.")


@app.command("collect")
def collect(
    scenes: Annotated[int, typer.Option(help="Scenes per object count (a run resumes: finished scenes are skipped).",
                                        min=1, max=100_000)] = 200,
    objects: Annotated[str, typer.Option(help="Comma-separated object counts.")] = "3,5,10,15,20",
    out: Annotated[Path, typer.Option(help="Data folder (shards/ inside).")] = Path("runs/grasp-data"),
) -> None:
    """Execute detector candidates in episode-like states of the training suite; one shard per scene."""
    counts = tuple(parse_counts(objects))
    writable_dir(out)
    from rich.progress import Progress

    from envs.grasp_data import GRASP_DATA_SUITE_SEED
    from envs.grasp_data import collect as run_collection

    total = scenes * len(counts)
    with Progress() as progress:
        task = progress.add_task("grasp-data scenes", total=total)
        attempts = run_collection(out, scenes, counts, GRASP_DATA_SUITE_SEED,
                                  on_scene=lambda _: progress.advance(task))
    typer.echo(f"wrote {attempts} attempts to {out / 'shards'} ({total} scenes of suite {GRASP_DATA_SUITE_SEED})")
