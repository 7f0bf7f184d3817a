"""Where an episode's time goes: exclusive wall time per named phase, for `xpgrl bench --profile`.

The env, perception and the runners mark their phases with `phase(name)` (or `@timed(name)`). Nothing
is measured unless a `PhaseRecorder` is recording, so the marks cost one global lookup otherwise.
Time is exclusive: a phase nested in another is the inner one's, not both; a phase opened with
`absorb=True` keeps everything nested in it (a reset is one phase, whatever it renders inside).
The clock is wall time by default; `recording(clock=time.process_time)` counts this process's CPU
seconds instead, which a machine shared with other jobs disturbs far less.
"""

from __future__ import annotations

import functools
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


@dataclass
class _Open:
    name: str
    start: float
    absorb: bool
    nested: float = 0.0
    """Seconds spent in phases nested in this one (subtracted from its own)."""


@dataclass
class PhaseRecorder:
    """Seconds and calls per phase while `recording()`; `total` is the wall time of the recording."""

    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    total: float = 0.0
    clock: Callable[[], float] = time.perf_counter
    _stack: list[_Open] = field(default_factory=list)

    def shares(self) -> dict[str, float]:
        """Each phase's share of the total, plus "other" for time in no phase (interpreter, glue)."""
        total = self.total or 1.0
        out = {name: seconds / total for name, seconds in sorted(self.seconds.items(), key=lambda kv: -kv[1])}
        out["other"] = max(0.0, 1.0 - sum(out.values()))
        return out


_ACTIVE: PhaseRecorder | None = None


@contextmanager
def recording(clock: Callable[[], float] = time.perf_counter) -> Iterator[PhaseRecorder]:
    """Record phases in this process until the block ends, timed by `clock`."""
    global _ACTIVE
    recorder, saved = PhaseRecorder(clock=clock), _ACTIVE
    _ACTIVE = recorder
    start = clock()
    try:
        yield recorder
    finally:
        recorder.total += clock() - start
        _ACTIVE = saved


@contextmanager
def phase(name: str, absorb: bool = False) -> Iterator[None]:
    """Attribute the block's time (minus nested phases, unless `absorb`) to `name`."""
    recorder = _ACTIVE
    if recorder is None or (recorder._stack and recorder._stack[-1].absorb):  # noqa: SLF001
        yield
        return
    stack = recorder._stack  # noqa: SLF001
    stack.append(_Open(name, recorder.clock(), absorb))
    try:
        yield
    finally:
        opened = stack.pop()
        elapsed = recorder.clock() - opened.start
        recorder.seconds[name] += elapsed - opened.nested
        recorder.calls[name] += 1
        if stack:
            stack[-1].nested += elapsed


def timed(name: str, absorb: bool = False) -> Callable[[F], F]:
    """Decorator form of `phase`."""
    def wrap(function: F) -> F:
        @functools.wraps(function)
        def timed_call(*args: Any, **kwargs: Any) -> Any:
            if _ACTIVE is None:
                return function(*args, **kwargs)
            with phase(name, absorb):
                return function(*args, **kwargs)
        return timed_call  # type: ignore[return-value]
    return wrap
