"""The threshold grid search ranks settings by efficiency at the motion limit, as its table says."""

from __future__ import annotations

import pandas as pd

from reports.threshold_grid import grid_table
from tests.cli_runner import invoke


def _episodes(successes: list[bool], motions: list[int], objects: int = 10) -> pd.DataFrame:
    return pd.DataFrame({"agent": "fixed-threshold", "objects": objects, "scene": range(len(successes)),
                         "suite_seed": 1, "success": successes, "motions": motions})


def test_the_winner_is_the_first_row_and_failing_fast_does_not_win():
    settings = {
        # Solves 2 of 4 in 2 motions; its failures stop after 1 motion (paper efficiency 50/1.5 = 33.3).
        (0.3, 0.5): _episodes([True, True, False, False], [2, 2, 1, 1]),
        # Solves 3 of 4 in 3 motions; its failure runs to the limit (paper efficiency 75/4.75 = 15.8).
        (0.5, 0.5): _episodes([True, True, True, False], [3, 3, 3, 10]),
    }
    table = grid_table(settings)
    # At the limit: (0.3, 0.5) is 50 / ((2+2+10+10)/4) = 8.33; (0.5, 0.5) is 75 / 4.75 = 15.79.
    assert (table.iloc[0].tau1, table.iloc[0].tau2) == (0.5, 0.5)
    assert table.set_index(["tau1", "tau2"]).loc[(0.3, 0.5), "mean_efficiency_at_limit"] == 50 / 6
    assert table.set_index(["tau1", "tau2"]).loc[(0.3, 0.5), "mean_efficiency"] > table.iloc[0].mean_efficiency
    assert list(table.mean_efficiency_at_limit) == sorted(table.mean_efficiency_at_limit, reverse=True)


def test_the_grid_refuses_the_final_suites(tmp_path):
    from perception.suites import FINAL_SUITE_SEEDS

    for seed in FINAL_SUITE_SEEDS:
        code, _, err = invoke(["tune", "thresholds", "--suite-seed", seed, "--out", tmp_path / "grid"])
        assert code == 2 and "is the test suite" in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    code, _, err = invoke(["tune", "thresholds", "--tau1", "0.3,1.5", "--out", tmp_path / "grid"])
    assert code == 2 and "thresholds must lie in [0, 1]" in err
    code, _, err = invoke(["tune", "thresholds", "--scorer", "bogus", "--out", tmp_path / "grid"])
    assert code == 2 and "--scorer must be analytic, learned or a grasp-model folder" in err
    assert not (tmp_path / "grid").exists()


def test_the_grid_plays_the_package_default_scorer_unless_told(tmp_path, monkeypatch):
    """The default search records fixed-threshold's default options; --scorer analytic now plays analytic."""
    from agents.runners import evaluation
    from perception.grasp_scoring import DEFAULT_SCORER

    played = []

    def evaluate(agent, options, out, **kwargs):
        played.append((agent, dict(options)))
        out.mkdir(parents=True)
        (out / "episodes.csv").write_text("")

    monkeypatch.setattr(evaluation, "evaluate", evaluate)
    monkeypatch.setattr("reports.threshold_grid.load_grid", lambda out, t1, t2: {
        (a, b): _episodes([True], [2]) for a in t1 for b in t2})
    code, out, err = invoke(["tune", "thresholds", "--tau1", "0.3", "--tau2", "0.5,0.7", "--out", tmp_path / "a"])
    assert code == 0, err
    assert DEFAULT_SCORER == "learned" and played == [("fixed-threshold", {"tau1": 0.3, "tau2": 0.5}),
                                                        ("fixed-threshold", {"tau1": 0.3, "tau2": 0.7})]
    assert out.splitlines()[0] == "tau1=0.3 tau2=0.5" and out.splitlines()[-1].startswith("winner: tau1=0.3 tau2=0.5")
    assert (tmp_path / "a" / "grid.csv").is_file()
    played.clear()
    assert invoke(["tune", "thresholds", "--tau1", "0.3", "--tau2", "0.5", "--scorer", "analytic",
                   "--out", tmp_path / "b"])[0] == 0
    assert played == [("fixed-threshold", {"tau1": 0.3, "tau2": 0.5, "scorer": "analytic"})]
    _, help_text, _ = invoke(["tune", "thresholds", "--help"])
    assert "package default, learned" in " ".join(help_text.split())


def _grid_folder(tmp_path, settings: dict[tuple[float, float], tuple[list[bool], list[int]]]):
    """A searched grid on disk: one records folder per setting, 2 object counts of the same scenes."""
    from agents.runners.records import EPISODE_COLUMNS, append_rows
    from reports.threshold_grid import setting_folder

    grid = tmp_path / "grid"
    for (tau1, tau2), (successes, motions) in settings.items():
        rows = [dict.fromkeys(EPISODE_COLUMNS, "") | {
            "agent": "fixed-threshold", "objects": objects, "scene": i, "suite_seed": 1, "success": s, "motions": m,
            "reason": "success" if s else "motion_limit", "commit": "abc1234", "config_hash": "f00", "sensing": "realistic",
            "wall_time_s": 1.0, "grasps": 1, "removals": 0, "pushes": 0, "camera_moves": 0, "infeasible": 0,
            "target_visible_fraction": 0.5}
            for objects in (5, 10) for i, (s, m) in enumerate(zip(successes, motions))]
        folder = setting_folder(grid, tau1, tau2)
        folder.mkdir(parents=True)
        append_rows(folder / "episodes.csv", rows, EPISODE_COLUMNS)
    return grid


def test_the_grid_page_ranks_every_setting_found_and_gives_the_winners_paired_margin(tmp_path):
    import numpy as np

    from reports.threshold_grid import discover_grid, winner_margins, write_grid

    grid = _grid_folder(tmp_path, {(0.3, 0.5): ([True] * 4, [2] * 4),             # always wins in 2 motions
                                   (0.3, 0.2): ([True] * 4, [2] * 4),             # the same scenes, the same way
                                   (0.7, 0.5): ([False, True, True, True], [10, 2, 2, 2])})
    (grid / "not-a-setting").mkdir()
    settings = discover_grid(grid)
    assert sorted(settings) == [(0.3, 0.2), (0.3, 0.5), (0.7, 0.5)]
    table = write_grid(grid, settings, "xpgrl analyse threshold-grid grid")
    assert (table.iloc[2].tau1, table.iloc[2].tau2) == (0.7, 0.5)
    margins = winner_margins(settings, (float(table.iloc[0].tau1), float(table.iloc[0].tau2))).set_index(["tau1", "tau2"])
    tie = margins.loc[(float(table.iloc[1].tau1), float(table.iloc[1].tau2))]
    assert tie.margin == tie.margin_low == tie.margin_high == 0.0   # identical play: no spread
    worse = margins.loc[(0.7, 0.5)]
    assert np.isclose(worse.margin, 50.0 - 75.0 / 4.0) and worse.margin_low <= worse.margin <= worse.margin_high
    assert worse.scenes == 8
    page = (grid / "grid.md").read_text()
    assert "`abc1234` (24 episodes)" in page and "`xpgrl analyse threshold-grid grid`" in page
    assert "**sensing**: realistic" in page and "3 settings, 24 episodes (8 a setting)" in page
    rows = [line for line in page.splitlines() if line.startswith("| 3 |")]
    assert rows and "| 0.7 | 0.5 | 75 | 75 |" in rows[0] and "+31.25 [" in rows[0]
    assert (grid / "grid.png").stat().st_size > 0 and (grid / "grid.csv").is_file()


def test_the_threshold_grid_command_writes_the_page_and_refuses_a_folder_without_a_grid(tmp_path):
    grid = _grid_folder(tmp_path, {(0.3, 0.5): ([True, False], [1, 10]), (0.5, 0.5): ([True, True], [3, 3])})
    code, out, err = invoke(["analyse", "threshold-grid", grid, "--out", tmp_path / "page"])
    assert code == 0, err
    assert out.startswith("winner: tau1=0.5 tau2=0.5") and (tmp_path / "page" / "grid.md").is_file()
    assert not (grid / "grid.md").exists()
    code, _, err = invoke(["analyse", "threshold-grid", tmp_path / "page"])
    assert code == 2 and "holds no grid setting" in err and len(err.strip().splitlines()) == 1
