"""The metrics every table uses (reports.metrics)."""

import pandas as pd
import pytest

from reports.metrics import metrics


def test_efficiency_counts_failures_at_their_motions_and_at_the_limit() -> None:
    episodes = pd.DataFrame({"agent": ["a"] * 4, "objects": [5] * 4,
                             "success": [True, True, False, False], "motions": [1, 3, 2, 10]})
    row = metrics(episodes).iloc[0]
    assert row.episodes == 4 and row.success_rate == pytest.approx(50.0)
    assert row.mean_motions == pytest.approx(4.0) and row.efficiency == pytest.approx(12.5)
    # The quick failure (2 motions) costs the full 10 here: mean motions (1 + 3 + 10 + 10) / 4 = 6.
    assert row.efficiency_at_limit == pytest.approx(50.0 / 6.0)


def test_quitting_early_raises_efficiency_but_not_efficiency_at_limit() -> None:
    persistent = pd.DataFrame({"agent": "p", "objects": 10, "success": [True, False], "motions": [2, 10]})
    quitter = pd.DataFrame({"agent": "q", "objects": 10, "success": [True, False], "motions": [2, 1]})
    table = metrics(pd.concat([persistent, quitter])).set_index("agent")
    assert table.loc["q", "efficiency"] > table.loc["p", "efficiency"]
    assert table.loc["q", "efficiency_at_limit"] == pytest.approx(table.loc["p", "efficiency_at_limit"])
