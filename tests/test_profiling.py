"""Phase timers: exclusive time per phase, absorbing phases, and the bench's episode profile."""

from __future__ import annotations

import time

from perception.profiling import phase, recording, timed


def test_nested_phases_are_counted_once_and_absorbing_ones_keep_their_insides():
    with recording() as recorder:
        with phase("outer"):
            time.sleep(0.03)
            with phase("inner"):
                time.sleep(0.02)
        with phase("whole", absorb=True):
            with phase("hidden"):
                time.sleep(0.01)
    assert set(recorder.seconds) == {"outer", "inner", "whole"}
    assert 0.025 < recorder.seconds["outer"] < 0.045  # its own 30 ms, not the inner 20 ms
    assert 0.015 < recorder.seconds["inner"] < 0.035
    assert recorder.seconds["whole"] >= 0.01
    shares = recorder.shares()
    assert abs(sum(shares.values()) - 1.0) < 1e-9 and shares["other"] >= 0.0


def test_nothing_is_recorded_outside_a_recording():
    calls = []

    @timed("work")
    def work(x: int) -> int:
        calls.append(x)
        return 2 * x

    assert work(3) == 6
    with recording() as recorder:
        assert work(4) == 8
    assert work(5) == 10
    assert recorder.calls == {"work": 1} and calls == [3, 4, 5]


def test_an_episode_profile_names_the_env_and_perception_phases():
    from agents.runners.benchmarks import profile_episodes

    recorder, motions = profile_episodes("fixed-threshold", objects=4, scenes=1)
    assert motions >= 1
    assert {"reset: build scene", "reset: spawn snapshot", "observation (raycast camera)", "grasp detection",
            "TSDF fusion", "policy"} <= set(recorder.seconds)
    assert any(name.startswith("physics: ") for name in recorder.seconds)
    assert sum(recorder.seconds.values()) <= recorder.total
