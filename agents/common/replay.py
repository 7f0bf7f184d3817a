"""Experience replay with surprise-prioritised sampling, and VPG's exploration schedule.

VPG replays past transitions ranked by surprise (|TD error| when last trained on): sorted from least
to most surprising, a rank is drawn from a power-law so the most surprising are replayed most, yet
every transition can be. The buffer is a set of named numpy columns, so it saves as safetensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EpsilonSchedule:
    """epsilon(t) = max(start * decay**t, floor): VPG's max(0.5 * 0.9998^t, 0.1)."""

    start: float = 0.5
    decay: float = 0.9998
    floor: float = 0.1

    def __call__(self, step: int) -> float:
        return max(self.start * self.decay ** step, self.floor)


class ReplayBuffer:
    """Fixed-capacity columns (the oldest rows are overwritten), each row with a surprise value."""

    def __init__(self, capacity: int, power: float = 2.0) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity, self.power = capacity, power
        self.columns: dict[str, np.ndarray] = {}
        self.surprise = np.zeros(capacity, dtype=np.float64)
        self.size = 0
        self.next = 0

    def __len__(self) -> int:
        return self.size

    def add(self, surprise: float = 0.0, **row: np.ndarray | float | int) -> int:
        """Store one row (every call names the same columns); returns its index."""
        if not self.columns:
            self.columns = {k: np.zeros((self.capacity, *np.shape(v)), dtype=np.asarray(v).dtype) for k, v in row.items()}
        if set(row) != set(self.columns):
            raise ValueError(f"a row needs the columns {sorted(self.columns)}, got {sorted(row)}")
        index = self.next
        for name, value in row.items():
            self.columns[name][index] = value
        self.surprise[index] = surprise
        self.next = (self.next + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return index

    def rows(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        return {name: column[indices] for name, column in self.columns.items()}

    def sample(self, n: int, rng: np.random.Generator, exclude: int | None = None) -> np.ndarray:
        """Up to `n` distinct indices, the most surprising most likely (VPG's power-law over surprise ranks)."""
        candidates = np.array([i for i in range(self.size) if i != exclude], dtype=np.int64)
        if len(candidates) == 0 or n < 1:
            return np.zeros(0, dtype=np.int64)
        ranked = candidates[np.argsort(self.surprise[candidates], kind="stable")]  # least surprising first
        picks: list[int] = []
        while len(picks) < min(n, len(ranked)):
            rank = int(np.round(rng.power(self.power) * (len(ranked) - 1)))
            if ranked[rank] not in picks:
                picks.append(int(ranked[rank]))
        return np.array(picks, dtype=np.int64)

    def update(self, indices: np.ndarray, surprise: np.ndarray) -> None:
        self.surprise[indices] = surprise

    # Saving (to resume training).
    def tensors(self) -> dict[str, np.ndarray]:
        data = {f"column.{name}": column[:self.size] for name, column in self.columns.items()}
        return data | {"surprise": self.surprise[:self.size], "state": np.array([self.size, self.next, self.capacity])}

    @classmethod
    def from_tensors(cls, tensors: dict[str, np.ndarray], power: float = 2.0) -> ReplayBuffer:
        size, next_index, capacity = (int(v) for v in tensors["state"])
        buffer = cls(capacity, power)
        for key, value in tensors.items():
            if key.startswith("column."):
                column = np.zeros((capacity, *value.shape[1:]), dtype=value.dtype)
                column[:size] = value
                buffer.columns[key.removeprefix("column.")] = column
        buffer.surprise[:size] = tensors["surprise"]
        buffer.size, buffer.next = size, next_index
        return buffer
