"""`xpgrl analyse final-table|grasp-cost|grasp-recall|ppo-curve|scene-difficulty|threshold-grid`: measurements made from records,
run folders or the simulator, each written where --out says."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from perception.suites import (
    ANALYSIS_SUITE_SEED,
    DEMO_SUITE_SEED,
    REALISTIC_FINAL_SUITE_SEED,
    RECALL_SUITE_SEED,
    VALIDATION_SUITE_SEED,
    refusal,
)
from xpgrl_cli.bench_cmd import DEFAULT_COUNTS, parse_counts
from xpgrl_cli.options import DEFAULT_SENSING, SensingOption, WorkersOption, checked_sensing, staged_output, writable_dir

app = typer.Typer(no_args_is_help=True, help="Analyses: final tables, what a failed grasp costs, detector recall, "
                                             "PPO learning curves, scene difficulty, threshold grids.")

ObjectsOption = Annotated[str, typer.Option(help="Comma-separated object counts.")]


def single_threaded() -> None:
    """One OpenMP thread per process unless the caller says otherwise (the scenes share a 2-core machine)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")


@app.command("final-table")
def final_table(
    methods: Annotated[list[str], typer.Argument(
        help="One method each: NAME=FOLDER[,FOLDER...], every FOLDER an `xpgrl eval --out` folder of one agent "
             "(one folder per training seed: a method's seeds are pooled, and paired per scene by their mean).",
        show_default=False)],
    reference: Annotated[str | None, typer.Option(help="The method the others are paired against.")] = None,
    suite_seed: Annotated[int, typer.Option(help="Only episodes of this suite count (default: the realistic "
                                                 "environment's final suite, `perception.suites`).", min=0)] =
    REALISTIC_FINAL_SUITE_SEED,
    out: Annotated[Path | None, typer.Option(help="Also write cells.csv, paired.csv (with --reference) and tables.md "
                                                  "here.")] = None,
) -> None:
    """Final figures on a final suite: cells per method and paired 95 % intervals of --reference minus each.

    Prints success %, mean motions (all episodes and successful ones), efficiency and efficiency with failures at
    the limit per object count, then --reference minus each other method (success points and efficiency at the
    limit, paired bootstrap over scenes).
    """
    if out is not None:
        writable_dir(out)
    from reports.final_table import FinalTableError, final_tables, write_final_tables

    try:
        table, pairs, text = final_tables(methods, suite_seed, reference)
    except FinalTableError as error:
        raise typer.BadParameter(str(error)) from None
    typer.echo(text)
    if out is not None:
        with staged_output(out) as scratch:
            write_final_tables(scratch, table, pairs, text)


@app.command("grasp-cost")
def grasp_cost(
    objects: ObjectsOption = DEFAULT_COUNTS,
    scenes: Annotated[int, typer.Option(help="Scenes 0..N-1 per object count.")] = 20,
    suite_seed: Annotated[int, typer.Option(help="An analysis suite (the final suites are refused).")] = ANALYSIS_SUITE_SEED,
    image_size: Annotated[str, typer.Option(help="WIDTHxHEIGHT of the camera.")] = "640x480",
    out: Annotated[Path, typer.Option(help="The forks, one JSON line each; episodes.jsonl (the originals) and "
                                           "cost.csv (the table) go beside it.")] = Path("runs/grasp-cost/forks.jsonl"),
    up_to_motion: Annotated[int, typer.Option(help="Tabulate the forks at motions 1..N only.")] = 10,
    seed: Annotated[int, typer.Option(help="Seed of the bootstrap.")] = 0,
    sensing: SensingOption = DEFAULT_SENSING,
) -> None:
    """What a failed target grasp costs: success from matched states after trying the grasp vs after a camera move.

    `fixed-threshold` (learned scorer, its tuned defaults) plays scenes 0..N-1 of the suite at each object count.
    Every decision whose target has a grasp candidate (Q_target > 0) is forked: branch A executes the best target
    grasp there, branch B moves the camera to the next-best view (Algorithm 1's branch when nothing clears a
    threshold); both then play `fixed-threshold` to the end of the episode, within the 10 motions counted from its
    start. The branch the policy took itself is the original episode's continuation; the other is replayed from the
    reset scene up to the decision, where the branch is forced. Every replay is checked to reach the decision bit
    for bit (frames hashed, motions and scores equal); a fork that fails the check is recorded with `replay_exact`
    false and left out of the table. A rerun skips the forks already recorded.
    """
    from reports.grasp_cost import GraspCostError, checked, measure_cost

    checked_sensing(sensing)
    try:
        checked(objects, scenes, suite_seed, image_size)  # bad values before anything is made
    except GraspCostError as error:
        raise typer.BadParameter(str(error)) from None
    writable_dir(out.parent)
    single_threaded()
    try:
        table = measure_cost(out, objects, scenes, suite_seed, image_size, up_to_motion, seed, echo=typer.echo,
                             note=lambda line: typer.echo(f"note: {line}", err=True), sensing=sensing)
    except GraspCostError as error:
        raise typer.BadParameter(str(error)) from None
    typer.echo(table.round(1).to_string(index=False))


@app.command("grasp-recall")
def grasp_recall(
    liftable: Annotated[int, typer.Option(help="Liftable targets to find per object count.", min=1)] = 30,
    max_scenes: Annotated[int, typer.Option(help="Scenes tried per object count at most.", min=1)] = 300,
    suite_seed: Annotated[int, typer.Option(help="A suite no choice is made on (the recall suite).", min=0)] =
        RECALL_SUITE_SEED,
    objects: ObjectsOption = DEFAULT_COUNTS,
    max_candidates: Annotated[int, typer.Option(help="The k of recall@k: a detector's best k candidates.", min=1)] = 8,
    scorer: Annotated[str, typer.Option(help="Ranks the candidates: learned (as the agents do, the package default) "
                                             "or analytic.")] = "learned",
    baseline: Annotated[str | None, typer.Option(help="A git commit whose detector (perception/grasps.py) is measured "
                                                      "beside the current one, on the same states.")] = None,
    scene_cache: Annotated[Path, typer.Option(help="Folder of scene snapshots.")] = Path("runs/scene-cache"),
    out: Annotated[Path, typer.Option(help="One JSON line per measured state (a rerun skips those there).")] =
        Path("runs/recall/states.jsonl"),
) -> None:
    """Detector recall: of visible targets some executable grasp lifts, the share the detector proposes a lifting grasp for.

    Per object count, scenes 0, 1, ... are played until --liftable targets at least half visible from the first
    view were found liftable (one of about 100 top-down grasps sampled from the target's true mesh lifts it) or
    --max-scenes were tried; every target candidate of the detector is executed from the same state. The table
    gives recall among the best --max-candidates (ranked by the learned and by the analytic score), among all
    candidates, and the share whose top-1 candidate lifts; a miss is explained by the detector's funnel (the first
    stage no candidate survived), "none lift" or "beyond top-k".
    """
    counts = parse_counts(objects)
    if scorer not in ("learned", "analytic"):
        raise typer.BadParameter(f"--scorer must be learned or analytic, got {scorer!r}")
    writable_dir(out.parent)
    single_threaded()
    import subprocess

    from reports.grasp_recall import RecallSettings, measure_recall

    try:
        measure_recall(out, counts, RecallSettings(liftable, max_scenes, suite_seed, max_candidates), scorer, baseline,
                       scene_cache, echo=typer.echo)
    except subprocess.CalledProcessError:
        raise typer.BadParameter(f"--baseline {baseline!r}: git has no perception/grasps.py at that commit") from None


@app.command("ppo-curve")
def ppo_curve(
    run: Annotated[Path, typer.Argument(help="An `xpgrl train` folder of a PPO agent (xpgrl, xpgrl-no-pg, "
                                             "xpgrl-no-nbv).", show_default=False)],
    scenes: Annotated[int, typer.Option(help="Scenes 0..N-1 per object count.", min=1)] = 10,
    objects: ObjectsOption = DEFAULT_COUNTS,
    suite_seed: Annotated[int, typer.Option(help="A validation suite (the final suites are refused).", min=0)] =
        VALIDATION_SUITE_SEED,
    workers: WorkersOption = 1,
    sample: Annotated[bool, typer.Option("--sample", help="Play sampled actions (into RUN/validation-sampled).")] = False,
    greedy: Annotated[bool, typer.Option("--greedy", help="Play the most probable actions (into "
                                                          "RUN/validation-greedy).")] = False,
    out: Annotated[Path | None, typer.Option(help="Folder of the curve (default: RUN/validation, or the forced "
                                                  "mode's).")] = None,
    sensing: Annotated[str | None, typer.Option(
        "--sensing", help="Sensing preset of the validation envs (ideal or realistic; default: the one the run trains "
                          "under).", show_default=False)] = None,
) -> None:
    """A PPO run's learning curve on a validation suite: every periodic checkpoint evaluated on the same scenes.

    Each `checkpoints/step_XXXXXX/` (and `final/`) plays scenes 0..N-1 of the suite at every object count into
    OUT/step_XXXXXX/, resumably: a rerun evaluates only what is new. The agent plays as `xpgrl eval` plays it
    (No-PG sampled, the others greedy) unless --sample or --greedy. Writes OUT/curve.csv (per checkpoint: success
    %, mean motions, efficiency at the limit, the shares of infeasible motions and of camera moves, the median
    thresholds, No-PG's median skill margin; for threshold agents the threshold diagnostics of
    `agents.thresholds.diagnostics`: quantiles, Spearman rho with motions left, visibility and the scores, the
    share of decisions differing from the tuned constants) and OUT/learning_curve.png (with those, and the
    policy's entropy, approximate KL and explained variance from RUN's training logs).
    """
    if error := refusal(suite_seed, "validate on a validation suite (1)"):
        raise typer.BadParameter(error)
    if sample and greedy:
        raise typer.BadParameter("--sample and --greedy exclude each other")
    if sensing is not None:
        checked_sensing(sensing)
    counts = parse_counts(objects)
    from reports.ppo_curve import CurveError, checkpoints, curve_folder, learning_curve, point_summary

    try:
        found = checkpoints(run)
    except CurveError as error:
        raise typer.BadParameter(str(error)) from None
    if not found:
        raise typer.BadParameter(f"{run} has no checkpoint yet")
    forced = "sampled" if sample else "greedy" if greedy else None
    writable_dir(out or curve_folder(run, forced))
    from agents.runners.evaluation import EvaluationError

    try:
        learning_curve(run, counts, scenes, suite_seed, workers, forced, out,
                       on_point=lambda steps, row: typer.echo(f"step {steps}: {point_summary(row)}"), sensing=sensing)
    except (CurveError, EvaluationError) as error:
        raise typer.BadParameter(str(error)) from None


@app.command("scene-difficulty")
def scene_difficulty(
    scenes: Annotated[int, typer.Option(help="Scenes 0..N-1 per object count.", min=1)] = 100,
    suite_seed: Annotated[int, typer.Option(help="Seed of the scene suite.", min=0)] = DEMO_SUITE_SEED,
    objects: ObjectsOption = DEFAULT_COUNTS,
) -> None:
    """How hidden the target is from the first view, per object count: the scenes must get harder.

    Prints, per count, the mean and quartiles of the target's visible fraction (visible pixels over the pixels it
    would cover with nothing in front), its distribution over bins (fully hidden, under 25/50/75/90 %, and at
    least 90 %: not occluded, which a scene should never be), and seconds per scene.
    """
    counts = parse_counts(objects)
    single_threaded()
    from reports.scene_difficulty import scene_difficulty as measure

    measure(counts, scenes, suite_seed, echo=typer.echo)


@app.command("threshold-grid")
def threshold_grid(
    grid: Annotated[Path, typer.Argument(help="An `xpgrl tune thresholds` folder (one tau1=X_tau2=Y records folder "
                                              "per setting).", show_default=False)],
    out: Annotated[Path | None, typer.Option(help="Where grid.csv, grid.md and grid.png go (default: GRID).",
                                             show_default=False)] = None,
) -> None:
    """A searched threshold grid as a results page: every setting found under GRID ranked by the search's rule,
    with the winner's paired margin over each (grid.csv, grid.md, grid.png). Plays nothing, so it reads a grid
    searched at any commit."""
    from agents.runners.records import RecordsError
    from reports.report import command_line
    from reports.threshold_grid import GridError, discover_grid, write_grid

    try:
        settings = discover_grid(grid)
    except (GridError, RecordsError) as error:
        raise typer.BadParameter(str(error)) from None
    target = out or grid
    writable_dir(target)
    try:
        table = write_grid(target, settings, command_line())
    except GridError as error:
        raise typer.BadParameter(str(error)) from None
    best = table.iloc[0]
    typer.echo(f"winner: tau1={best.tau1:g} tau2={best.tau2:g} (mean efficiency at the limit "
               f"{best.mean_efficiency_at_limit:.2f}); page in {target / 'grid.md'}")
