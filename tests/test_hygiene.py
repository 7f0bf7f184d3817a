"""The test suite itself: a deadlock fails instead of hanging, and the slow set stays out of the default run."""

from __future__ import annotations


def test_a_timeout_is_set(pytestconfig):
    assert 0 < float(pytestconfig.getini("timeout")) <= 300


def test_slow_tests_are_deselected_by_default(pytestconfig):
    assert "slow" in " ".join(pytestconfig.getini("markers"))
    addopts = pytestconfig.getini("addopts")
    assert addopts[addopts.index("-m") + 1] == "not slow"
