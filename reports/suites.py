"""The test suite: the one evaluation suite kept for final figures (the README's "Seeds and suites").

Every choice (merges, defaults, grids, analyses) is made on other suites, so the scripts that make
choices refuse it.
"""

from __future__ import annotations

FINAL_TEST_SUITE_SEED = 6
"""Suite seed of the final figures, used for nothing else."""


def refusal(suite_seed: int, instead: str) -> str | None:
    """The one-line error for a choice asked on the test suite, or None for any other suite."""
    if suite_seed != FINAL_TEST_SUITE_SEED:
        return None
    return f"suite seed {FINAL_TEST_SUITE_SEED} is the test suite, kept for final figures; {instead}"
