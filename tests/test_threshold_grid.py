"""The threshold grid search ranks settings by efficiency at the motion limit, as its table says."""

from __future__ import annotations

import pandas as pd

from reports.threshold_grid import grid_table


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


def test_the_grid_refuses_the_test_suite():
    import subprocess
    import sys
    from pathlib import Path

    from reports.suites import FINAL_TEST_SUITE_SEED

    repo = Path(__file__).resolve().parents[1]
    result = subprocess.run([sys.executable, "scripts/threshold_grid.py", "--suite-seed", str(FINAL_TEST_SUITE_SEED)],
                            cwd=repo, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "is the test suite" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
