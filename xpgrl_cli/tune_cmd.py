"""`xpgrl tune thresholds`: the grid search of fixed-threshold's constant thresholds on a validation suite."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from perception.suites import VALIDATION_SUITE_SEED, refusal
from xpgrl_cli.bench_cmd import DEFAULT_COUNTS, parse_counts
from xpgrl_cli.options import DEFAULT_SENSING, SensingOption, WorkersOption, checked_sensing, writable_dir

app = typer.Typer(no_args_is_help=True, help="Tune what agents take as constants, on a validation suite.")


def parse_thresholds(text: str, flag: str) -> list[float]:
    """'0.3,0.5' -> [0.3, 0.5]; each in [0, 1]."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise typer.BadParameter(f"{flag} must be comma-separated numbers, got {text!r}") from None
    if not all(0.0 <= v <= 1.0 for v in values):
        raise typer.BadParameter(f"thresholds must lie in [0, 1], got {text}")
    return values


def checked_scorer(scorer: str | None) -> str:
    """--scorer as given, or the package default (`perception.grasps.DEFAULT_SCORER`: loaded only when needed)."""
    if scorer is None:
        from perception.grasp_scoring import DEFAULT_SCORER

        return DEFAULT_SCORER
    if scorer not in ("analytic", "learned") and not Path(scorer).is_dir():
        raise typer.BadParameter(f"--scorer must be analytic, learned or a grasp-model folder, got {scorer!r}")
    return scorer


@app.command("thresholds")
def thresholds(
    tau1: Annotated[str, typer.Option(help="Comma-separated target-grasp thresholds to try, each in [0, 1].")] =
        "0.3,0.5,0.7,0.85",
    tau2: Annotated[str, typer.Option(help="Comma-separated occluder thresholds to try, each in [0, 1].")] = "0.3,0.5,0.7",
    objects: Annotated[str, typer.Option(help="Comma-separated object counts.")] = DEFAULT_COUNTS,
    scenes: Annotated[int, typer.Option(help="Scenes 0..N-1 per object count.", min=1)] = 25,
    suite_seed: Annotated[int, typer.Option(help="A validation suite (the final suites are refused).", min=0)] =
        VALIDATION_SUITE_SEED,
    scorer: Annotated[str | None, typer.Option(
        help="Grasp scorer: learned, analytic or a grasp-model folder (default: the package default, learned; "
             "scripts/threshold_grid.py defaulted to analytic).", show_default=False)] = None,
    workers: WorkersOption = None,
    out: Annotated[Path, typer.Option(help="One records folder per setting (a killed search resumes), and grid.csv.")] =
        Path("runs/threshold-grid"),
    sensing: SensingOption = DEFAULT_SENSING,
) -> None:
    """Grid search of fixed-threshold's constant (tau1, tau2) on a validation suite; prints and writes the ranked table.

    Each setting is evaluated into its own folder under --out (a killed search resumes); the winner (the highest
    mean efficiency at the motion limit over the object counts, ties broken by mean success) is the first row of
    grid.csv. grid.md and grid.png lay the grid out as a results page (`xpgrl analyse threshold-grid` rewrites
    them from the folder). Its thresholds are what `fixed-threshold` takes by default (`TUNED_THRESHOLDS`, per scorer).
    """
    tau1s, tau2s = parse_thresholds(tau1, "--tau1"), parse_thresholds(tau2, "--tau2")
    counts = parse_counts(objects)
    if error := refusal(suite_seed, "tune on a validation suite (1)"):
        raise typer.BadParameter(error)
    chosen = checked_scorer(scorer)
    checked_sensing(sensing)
    writable_dir(out)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from agents.runners.evaluation import EvaluationError
    from reports.report import command_line
    from reports.threshold_grid import search

    try:
        table = search(tau1s, tau2s, counts, scenes, suite_seed, chosen, out, workers,
                       on_setting=lambda t1, t2: typer.echo(f"tau1={t1:g} tau2={t2:g}"), sensing=sensing,
                       command=command_line())
    except EvaluationError as error:
        raise typer.BadParameter(str(error)) from None
    typer.echo(table.round(2).to_string(index=False))
    best = table.iloc[0]
    typer.echo(f"winner: tau1={best.tau1:g} tau2={best.tau2:g} (mean efficiency at the limit "
               f"{best.mean_efficiency_at_limit:.2f})")
