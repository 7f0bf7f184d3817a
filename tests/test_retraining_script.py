"""scripts/retraining.sh: every command it would run is one the CLI accepts, and stage 2 takes the kept variant's flags."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
from pathlib import Path

import typer
from typer._click.exceptions import ClickException

from agents.registry import SHIPPED_CHECKPOINTS
from agents.runners.records import EPISODE_COLUMNS, append_rows
from xpgrl_cli.app import app

ROOT = Path(__file__).resolve().parents[1]


def refusal(argv: list[str]) -> str | None:
    """The CLI's parse error for `xpgrl ARGV` (options and arguments only, nothing run), or None."""
    command = typer.main.get_command(app)
    try:
        context = command.make_context("xpgrl", list(argv))
        rest = list(argv)
        while hasattr(command, "resolve_command"):
            name, command, rest = command.resolve_command(context, rest)
            context = command.make_context(name, rest, parent=context)
    except ClickException as error:
        return error.format_message()
    return None


def validation_records(folder: Path, motions: int) -> None:
    """Episodes that all succeed in `motions` motions: the fewer, the more efficient."""
    folder.mkdir(parents=True)
    rows = [dict.fromkeys(EPISODE_COLUMNS, "") | {
        "agent": "xpgrl", "objects": objects, "scene": scene, "suite_seed": 1, "success": True, "motions": motions,
        "wall_time_s": 1.0, "grasps": 1, "removals": motions - 1, "pushes": 0, "camera_moves": 0, "infeasible": 0,
        "target_visible_fraction": 0.5} for objects in (5, 10, 15, 20) for scene in range(2)]
    append_rows(folder / "episodes.csv", rows, EPISODE_COLUMNS)


def planned_commands(runs: Path) -> list[list[str]]:
    done = subprocess.run(["bash", str(ROOT / "scripts/retraining.sh"), "all"], capture_output=True, text=True,
                          env={**os.environ, "XPGRL": "echo", "RUNS": str(runs)}, check=True)
    return [shlex.split(line) for line in done.stdout.splitlines() if line.strip()]


def test_the_cli_refuses_an_unknown_option():
    assert refusal(["eval", "--agent", "xpgrl", "--no-such-option", "1"]) is not None
    assert refusal(["eval", "--agent", "xpgrl"]) is None


def test_every_planned_command_parses_and_stage_two_takes_the_kept_flags(tmp_path):
    for variant, motions in (("beta-ml", 4), ("beta", 2), ("squashed-ml", 3)):
        validation_records(tmp_path / f"val-xpgrl-seed0-{variant}", motions)
    (tmp_path / "threshold-grid").mkdir()
    (tmp_path / "threshold-grid/grid.csv").write_text("tau1,tau2,mean_efficiency_at_limit\n0.3,0.2,20\n0.15,0.05,19\n")
    commands = planned_commands(tmp_path)
    assert len(commands) > 40
    assert [(command, error) for command in commands if (error := refusal(command))] == []
    seeds = [c for c in commands if c[:3] == ["train", "--agent", "xpgrl"] and "--seed" in c and c[c.index("--seed") + 1] != "0"]
    assert len(seeds) == 2 and all("--no-motions-left" in c and "beta" in c for c in seeds)
    fixed = [c for c in commands if c[:3] == ["eval", "--agent", "fixed-threshold"]]
    assert fixed and all(c[c.index("--tau1") + 1] == "0.3" and c[c.index("--tau2") + 1] == "0.2" for c in fixed)
    assert not any("--suite-seed" in c and c[c.index("--suite-seed") + 1] not in ("1", "8") for c in commands)


def test_without_stage_one_records_the_kept_variant_is_the_shipped_xpgrls(tmp_path):
    (tmp_path / "threshold-grid").mkdir()
    (tmp_path / "threshold-grid/grid.csv").write_text("tau1,tau2,mean_efficiency_at_limit\n0.3,0.2,20\n")
    commands = planned_commands(tmp_path)  # a machine that did not run stage 1: its records are not there
    seeds = [c for c in commands if c[:3] == ["train", "--agent", "xpgrl"] and "--seed" in c and c[c.index("--seed") + 1] != "0"]
    shipped = json.loads((SHIPPED_CHECKPOINTS / "xpgrl" / "provenance.json").read_text())["command"]
    assert len(seeds) == 2 and all(c[c.index("--action-dist") + 1] in shipped for c in seeds)
    assert all(("--no-motions-left" in c) == ("--no-motions-left" in shipped) for c in seeds)
    # measure and final read the shipped checkpoints, not run folders of an earlier machine
    later = [c for c in commands if c[0] == "eval" and (c[c.index("--suite-seed") + 1] == "8" or "--no-frozen" in c)]
    evaluated = [c[c.index("--checkpoint") + 1] for c in later if "--checkpoint" in c]
    assert evaluated and all(Path(path).parts[:2] == ("agents", "checkpoints") for path in evaluated)


def _stage(stage: str, runs: Path, grid: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(ROOT / "scripts/retraining.sh"), stage], capture_output=True, text=True,
                          env={**os.environ, "XPGRL": "echo", "RUNS": str(runs), "GRID": str(grid)})


def test_the_constants_come_from_the_shipped_grid_on_a_machine_without_the_grid_run(tmp_path):
    runs, shipped = tmp_path / "runs", tmp_path / "grid.csv"
    refused = _stage("floor", runs, shipped)  # neither this machine's grid nor a shipped one: no guessed constants
    assert refused.returncode != 0 and "run the grid stage first" in refused.stderr and refused.stdout == ""
    shipped.write_text("tau1,tau2,mean_efficiency_at_limit\n0.5,0.4,18\n0.3,0.2,17\n")
    fixed = [shlex.split(line) for line in _stage("final", runs, shipped).stdout.splitlines()
             if line.startswith("eval --agent fixed-threshold")]
    assert len(fixed) == 1 and fixed[0][fixed[0].index("--tau1") + 1] == "0.5" and fixed[0][fixed[0].index("--tau2") + 1] == "0.4"
    (runs / "threshold-grid").mkdir(parents=True)  # this machine's own grid comes first
    (runs / "threshold-grid/grid.csv").write_text("tau1,tau2,mean_efficiency_at_limit\n0.05,0.2,19\n")
    floor = [shlex.split(line) for line in _stage("floor", runs, shipped).stdout.splitlines()
             if line.startswith("eval --agent fixed-threshold")]
    assert len(floor) == 2 and all(c[c.index("--tau1") + 1] == "0.05" for c in floor)
