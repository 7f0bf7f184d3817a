"""`xpgrl bench`: what an env step costs, against a bare TinyRenderer frame of the same scene."""

from __future__ import annotations

from typing import Annotated

import typer

from perception.task import OBJECT_COUNTS

DEFAULT_COUNTS = ",".join(map(str, OBJECT_COUNTS))
"""The paper's object counts as a --objects default."""


def bench(
    objects: Annotated[str, typer.Option(help="Comma-separated object counts.")] = DEFAULT_COUNTS,
    scenes: Annotated[int, typer.Option(help="Scenes per object count.", min=1)] = 3,
    steps: Annotated[int, typer.Option(help="Random motions per scene.", min=1)] = 6,
) -> None:
    """Median ms per env step (one motion + the new observation) at each object count, on one core."""
    counts = parse_counts(objects)
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from rich.console import Console
    from rich.table import Table

    from envs.benchmark import measure

    table = Table("objects", "step ms", "observe ms", "tiny frame ms", "step / tiny frame", "reset ms")
    for n in counts:
        cost = measure(n, scenes=scenes, steps=steps)
        table.add_row(str(n), f"{cost.step_ms:.1f}", f"{cost.observe_ms:.1f}", f"{cost.tiny_frame_ms:.1f}",
                      f"{cost.ratio:.2f}", f"{cost.reset_ms:.0f}")
    Console().print(table)


def parse_counts(text: str) -> list[int]:
    """'5,10,20' -> [5, 10, 20]; each between 1 and 30, none twice."""
    try:
        counts = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise typer.BadParameter(f"object counts must be comma-separated whole numbers, got {text!r}") from None
    if not counts or any(not 1 <= n <= 30 for n in counts):
        raise typer.BadParameter(f"object counts must be between 1 and 30, got {text!r}")
    twice = sorted({n for n in counts if counts.count(n) > 1})
    if twice:
        raise typer.BadParameter(f"object count {twice[0]} is given twice in {text!r}")
    return counts
