"""Phase timers: exclusive time per phase, absorbing phases, and the bench's episode profile."""

from __future__ import annotations

import pytest

from perception.profiling import phase, recording, timed


def test_nested_phases_are_counted_once_and_absorbing_ones_keep_their_insides():
    ticks = iter(range(100))
    with recording(clock=lambda: float(next(ticks))) as recorder:  # a clock that ticks once per reading
        with phase("outer"):  # opens at 1
            with phase("inner"):  # 2 .. 3
                pass
        # outer closes at 4: 3 ticks, 1 of them the inner phase's
        with phase("whole", absorb=True):  # 5 .. 6: the nested phase reads no clock
            with phase("hidden"):
                pass
    assert dict(recorder.seconds) == {"outer": 2.0, "inner": 1.0, "whole": 1.0}
    assert recorder.total == 7.0 and recorder.calls == {"outer": 1, "inner": 1, "whole": 1}
    shares = recorder.shares()
    assert sum(shares.values()) == pytest.approx(1.0) and shares["other"] == pytest.approx(3.0 / 7.0)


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
