"""The off-policy trainer's learner process: its steps are the in-process steps bit for bit, the parent decides with
the weights it writes, a checkpoint takes its optimizer state and replay, and a failure in it is an error here."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from agents.common.qlearning import Learner
from agents.common.replay import ReplayBuffer
from agents.runners.learner_process import LearnerProcess, LearnerProcessError, learn_rows, restore


def _learner(seed: int = 0) -> Learner:
    torch.manual_seed(seed)
    net = nn.Linear(3, 2)

    def executed(network: nn.Module, rows: dict[str, np.ndarray]) -> torch.Tensor:
        q = network(torch.as_tensor(rows["x"]))
        return q[torch.arange(len(q)), torch.as_tensor(rows["branch"], dtype=torch.long)]

    def best_next(network: nn.Module, rows: dict[str, np.ndarray]) -> torch.Tensor:
        return network(torch.as_tensor(rows["next_x"])).max(dim=1).values

    return Learner(net, torch.optim.Adam(net.parameters(), lr=0.01), ReplayBuffer(16), 0.5, executed, best_next)


def _transitions(count: int) -> list[dict[str, list[dict[str, object]]]]:
    rng = np.random.default_rng(1)
    return [{"qmap": [{"x": rng.normal(size=3).astype(np.float32), "branch": int(rng.integers(2)),
                       "next_x": rng.normal(size=3).astype(np.float32), "reward": np.float32(rng.normal()),
                       "done": np.float32(0.0)}]} for _ in range(count)]


def test_steps_in_the_child_are_the_in_process_steps_and_the_parent_sees_their_weights():
    alone, served = {"qmap": _learner()}, {"qmap": _learner()}
    initial = served["qmap"].network.weight.detach().clone()
    child = LearnerProcess(served, np.random.default_rng(7))
    try:
        rng = np.random.default_rng(7)
        for rows in _transitions(6):
            expected = learn_rows(alone, rows, rng)
            child.submit(rows)
            assert child.result() == expected
            # Shared memory: the parent's copy of the network holds the child's update as soon as the step is done.
            assert torch.equal(served["qmap"].network.weight, alone["qmap"].network.weight)
        assert not torch.equal(served["qmap"].network.weight, initial)
        for name, (optimizer_state, replay) in child.state().items():
            restore(served[name], optimizer_state, replay)
    finally:
        child.close()
    assert not child.process.is_alive()
    mine, theirs = served["qmap"], alone["qmap"]
    assert mine.buffer.size == theirs.buffer.size == 6
    assert all(np.array_equal(a, b) for a, b in zip(mine.buffer.tensors().values(), theirs.buffer.tensors().values()))
    ours, reference = mine.optimizer.state_dict()["state"], theirs.optimizer.state_dict()["state"]
    assert ours.keys() == reference.keys()
    assert all(torch.equal(ours[k][field], reference[k][field]) for k in ours for field in ("step", "exp_avg", "exp_avg_sq"))


def test_a_failure_in_the_child_is_an_error_with_its_traceback():
    child = LearnerProcess({"qmap": _learner()}, np.random.default_rng(0))
    try:
        child.submit({"qmap": [{"wrong_column": np.zeros(3, np.float32), "reward": np.float32(0)}]})
        with pytest.raises(LearnerProcessError, match="KeyError|ValueError"):
            child.result()
    finally:
        child.close()
    assert not child.process.is_alive()
