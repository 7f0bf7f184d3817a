"""Final figures: pooled seeds, paired intervals on hand-built episodes, and `xpgrl analyse final-table`'s refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from agents.runners.records import EPISODE_COLUMNS, append_rows
from reports.final_table import FinalTableError, cells, markdown, method_records, paired, per_scene
from tests.cli_runner import invoke


def episodes(agent: str, successes: list[bool], motions: list[int], objects: int = 5, suite_seed: int = 6) -> pd.DataFrame:
    return pd.DataFrame({"agent": agent, "objects": objects, "scene": range(len(successes)), "suite_seed": suite_seed,
                         "success": successes, "motions": motions})


def test_a_methods_seeds_are_pooled_and_paired_by_their_mean():
    seed0 = episodes("xpgrl", [True, True, False, True], [1, 2, 10, 3])
    seed1 = episodes("xpgrl", [True, False, False, True], [1, 10, 10, 5])
    other = episodes("fixed-threshold", [True, False, False, False], [2, 10, 10, 10])
    table = cells({"xpgrl": [seed0, seed1], "fixed-threshold": [other]})
    assert list(table.method) == ["xpgrl", "fixed-threshold"]
    assert table.episodes.tolist() == [8, 4] and table.success_rate.tolist() == [62.5, 25.0]
    assert np.isclose(table.mean_motions[0], 42 / 8) and np.isclose(table.mean_motions_success[0], 12 / 5)
    scenes = per_scene([seed0, seed1])
    assert scenes.success.tolist() == [1.0, 0.5, 0.0, 1.0] and scenes.motions.tolist() == [1.0, 6.0, 10.0, 4.0]
    pairs = paired([seed0, seed1], {"fixed-threshold": [other]}, resamples=500)
    row = pairs.iloc[0]
    assert row.scenes == 4 and np.isclose(row.success_difference, 62.5 - 25.0)
    assert row.success_low <= row.success_difference <= row.success_high
    expected = 100 * 0.625 / np.mean([1, 6, 10, 4]) - 100 * 0.25 / np.mean([2, 10, 10, 10])
    assert np.isclose(row.efficiency_at_limit_difference, expected)


def test_an_agent_that_always_wins_has_an_interval_without_spread():
    a = episodes("a", [True] * 5, [1] * 5)
    b = episodes("b", [False] * 5, [10] * 5)
    row = paired([a], {"b": [b]}, resamples=200).iloc[0]
    assert row.success_low == row.success_high == 100.0
    assert row.efficiency_at_limit_difference == row.efficiency_at_limit_low == 100.0


def test_seeds_on_different_scenes_and_empty_records_are_refused():
    with pytest.raises(FinalTableError, match="different scenes"):
        per_scene([episodes("a", [True], [1]), episodes("a", [True, True], [1, 1])])
    with pytest.raises(FinalTableError, match="without episodes"):
        cells({"a": [episodes("a", [], [])]})


def test_markdown_lays_methods_out_by_object_count():
    table = cells({"a": [pd.concat([episodes("a", [True], [2], objects=5), episodes("a", [False], [10], objects=10)])]})
    text = markdown(table, "success_rate")
    assert text.splitlines()[0] == "| method | 5 | 10 |" and text.splitlines()[2] == "| a | 100.0 | 0.0 |"


def _folder(tmp_path: Path, name: str, agents: list[str]) -> Path:
    folder = tmp_path / name
    folder.mkdir()
    rows = [dict.fromkeys(EPISODE_COLUMNS, "") | {"agent": agent, "objects": 5, "scene": i, "suite_seed": 8,
                                                     "success": True, "motions": 1, "wall_time_s": 1.0, "grasps": 1,
                                                     "removals": 0, "pushes": 0, "camera_moves": 0, "infeasible": 0,
                                                     "target_visible_fraction": 0.5}
            for i, agent in enumerate(agents)]
    append_rows(folder / "episodes.csv", rows, EPISODE_COLUMNS)
    return folder


def test_the_command_writes_its_tables_and_refuses_mixed_folders(tmp_path):
    a, b = _folder(tmp_path, "a", ["xpgrl"] * 2), _folder(tmp_path, "b", ["random"] * 2)
    code, out, err = invoke(["analyse", "final-table", f"xpgrl={a}", f"random={b}", "--reference", "xpgrl",
                             "--out", tmp_path / "out"])
    assert code == 0, err
    text = (tmp_path / "out" / "tables.md").read_text()
    assert (tmp_path / "out" / "paired.csv").is_file() and "xpgrl minus each" in text
    assert (tmp_path / "out" / "cells.csv").is_file() and out == text + "\n"  # the tables as printed
    assert text.startswith("## Suite seed 8\n")  # the final suite of the realistic environment by default
    mixed = _folder(tmp_path, "mixed", ["xpgrl", "random"])
    code, _, err = invoke(["analyse", "final-table", f"both={mixed}"])
    assert code == 2 and err.startswith("error: ") and "both: " in err and "expected one" in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = invoke(["analyse", "final-table", f"xpgrl={a}", "--reference", "vpg"])
    assert code == 2 and "is not one of xpgrl" in err and "Traceback" not in err
    code, _, err = invoke(["analyse", "final-table", f"xpgrl={tmp_path / 'nowhere'}"])
    assert code == 2 and "no episodes.csv" in err


def test_a_method_spec_names_its_folders(tmp_path):
    a = _folder(tmp_path, "a", ["xpgrl"] * 2)
    name, seeds = method_records(f"xpgrl={a},{a}", 8)
    assert name == "xpgrl" and [len(s) for s in seeds] == [2, 2]
    with pytest.raises(FinalTableError, match="expected NAME=FOLDER"):
        method_records("xpgrl", 8)
    with pytest.raises(FinalTableError, match="0 agents on suite seed 1"):
        method_records(f"xpgrl={a}", 1)
